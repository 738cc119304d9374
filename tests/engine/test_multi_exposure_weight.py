"""multi_exposure's regulariser and weight by leaving each frame out (engine.systems.
multi_exposure): on a zoo sample that nothing was chosen on, they beat TV at the noise rule's
weight (the default before) on every member and the best single frame (its true box and
offset, its best weight: an oracle) by a margin; the bracketing search itself; one frame keeps
the rule."""

from __future__ import annotations

import numpy as np

import engine
from api_schemas import parse_spec
from engine.auto.bracket import log_bracket_minimum
from engine.systems.multi_exposure import (
    L2_LEFT_OUT_FACTOR,
    NOISE_POWER,
    NOISE_REFERENCE,
    TV_WEIGHT,
)
from scenes import zoo
from scenes.zoo_captures import case, psnr
from tests.marks import slow

SAMPLE = zoo.sample(6, seed=53)  # natural, shapes, smooth; panning and a crossing object


def _run(c, **recon):
    return engine.reconstruct(parse_spec({"model": c.model, "recon": recon}), c.arrays)


@slow
def test_the_left_out_choice_beats_tv_at_the_noise_rule_on_every_member() -> None:
    over_rule, over_single, picks = [], [], set()
    for member in SAMPLE:
        c = case("multi_exposure", member)
        chosen = _run(c, quality="fast")  # the weight's choice alone, before any refinement
        model = chosen.report.model
        trials = dict((w, s) for w, s in model["weight_trials"])
        factor = L2_LEFT_OUT_FACTOR if model["regularizer"] == "l2" else 1.0
        assert model["weight"] == factor * min(trials, key=trials.get)
        assert model["weight_reason"].startswith("left-one-frame-out")
        assert model["regularizer_reason"].startswith("auto: the regulariser whose fit")
        picks.add(model["regularizer"])
        rule = TV_WEIGHT * (max(model["noise_estimate"], 1e-6) / NOISE_REFERENCE) ** NOISE_POWER
        ruled = _run(c, weight=rule, quality="fast")
        ours = psnr(chosen.array, c.truth)
        over_rule.append(ours - psnr(ruled.array, c.truth))
        over_single.append(ours - psnr(c.baseline, c.truth))
    # measured on this sample: over TV at the rule's weight +0.69 .. +11.07 dB (mean +4.66; l2
    # chosen on the smooth members and one photograph), over the oracle single frame (its
    # padding unknown too) +0.12 .. +7.58, mean +3.51 with l2's left-out weight doubled (+0.19
    # .. +7.58, mean +3.39 as found; +2.82 .. +9.55 over the periodic single frame while the
    # final solve fitted the reflected padding as data)
    assert picks == {"tv", "l2"}
    assert min(over_rule) >= 0.0, over_rule
    assert np.mean(over_rule) >= 2.0, over_rule
    assert min(over_single) >= -0.3, over_single
    assert np.mean(over_single) >= 2.5, over_single


def test_the_search_brackets_a_minimum_on_either_side_of_its_start() -> None:
    def score(w: float) -> float:
        return (np.log2(w) - 3.0) ** 2  # lowest at w = 8

    best, trials, ended = log_bracket_minimum(score, 1.0)
    assert best == 8.0 and ended.startswith("bracketed") and 16.0 in trials
    best, trials, _ = log_bracket_minimum(score, 64.0)
    assert best == 8.0 and 4.0 in trials and 128.0 in trials
    best, _, ended = log_bracket_minimum(score, 2.0**-10, max_steps=3)
    assert best == 2.0**-7 and ended.startswith("at the edge")


def test_one_frame_keeps_the_rule() -> None:
    c = case("multi_exposure", SAMPLE[0])
    model = dict(c.model, blur_lengths_px=c.model["blur_lengths_px"][:1])
    result = engine.reconstruct(
        parse_spec({"model": model}), {"measurements": c.arrays["measurements"][:1]}
    )
    assert "one frame leaves none out" in result.report.model["weight_reason"]
    assert result.report.model["weight_trials"] is None


def test_a_time_budget_stops_the_search_and_is_said() -> None:
    c = case("multi_exposure", SAMPLE[2])
    result = _run(c, time_budget_s=0.01)
    model = result.report.model
    assert np.all(np.isfinite(result.array))
    assert "time budget" in model["weight_reason"], model["weight_reason"]
    assert len(model["weight_trials"] or []) <= 1  # at most the start's fit
