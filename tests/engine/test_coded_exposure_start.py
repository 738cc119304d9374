"""coded_exposure's quality mode chooses its start (per-frame TV, the published GAP-TV, 3-D
TV, or spatial TV with sparse changes in time) by hold-out
(engine.systems.coded_exposure_start): on a zoo sample that no constant was chosen on, the
choice gains on the mean over always starting from per-frame TV and never costs much on a
member where it picks the start that ends worse."""

from __future__ import annotations

import numpy as np
import pytest

import engine
import engine.systems.coded_exposure as coded_exposure
from api_schemas import parse_spec
from scenes import zoo
from scenes.zoo_captures import case, psnr

SAMPLE = zoo.sample(9, seed=41)  # every family panning, with a crossing object, and still


REAL_CHOOSE_START = coded_exposure.choose_start


def _per_frame_only(*args, **kwargs):
    _, report, seconds = REAL_CHOOSE_START(*args, **kwargs)
    return "tv", {**report, "start": "tv"}, seconds


def _psnr(c) -> tuple[float, dict]:
    result = engine.reconstruct(parse_spec({"model": c.model}), c.arrays)
    return psnr(result.array, c.truth), result.report.model


def test_the_held_out_start_beats_always_starting_from_per_frame_tv(monkeypatch) -> None:
    chosen, per_frame, picks = [], [], []
    for member in SAMPLE:
        c = case("coded_exposure", member)
        score, model = _psnr(c)
        assert model["prior"] == f"gap_{model['start']}+nonlocal_lowrank"
        assert set(model["start_scores"]) == {"tv", "tv_3d", "tv_3d_time"}
        assert model["start"] == min(model["start_scores"], key=model["start_scores"].get)
        chosen.append(score)
        picks.append(model["start"])
        with monkeypatch.context() as patch:
            patch.setattr(coded_exposure, "choose_start", _per_frame_only)
            per_frame.append(_psnr(c)[0])
    gains = np.asarray(chosen) - np.asarray(per_frame)
    # measured on this sample: 0.00 .. +7.70 dB, mean +1.96 (0.00 .. +4.41, mean +1.07 with the
    # first two starts alone); 3-D TV chosen on 3 of 9, sparse changes in time on 3 (both
    # crossing objects that are not smooth, the still shapes); on
    # scenes.simulate_coded_exposure seed 0 the choice of the first two cost 1.13 dB
    assert {"tv", "tv_3d", "tv_3d_time"} <= set(picks)
    assert gains.min() >= -1.2, gains
    assert gains.mean() >= 1.4, gains


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_the_choice_is_the_same_in_either_precision(precision: str) -> None:
    c = case("coded_exposure", SAMPLE[4])  # shapes crossing: this start ends 4.1 dB better
    result = engine.reconstruct(
        parse_spec({"model": c.model, "recon": {"precision": precision}}), c.arrays
    )
    model = result.report.model
    assert model["start"] == "tv_3d_time"
    scores = model["start_scores"]
    assert scores["tv_3d_time"] < 0.9 * min(scores["tv"], scores["tv_3d"])  # 0.132 / 0.149
    assert "held-out measurements" in model["start_reason"]
