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
import engine.systems.coded_exposure_still as coded_exposure_still
from api_schemas import parse_spec
from bench.sci_data import load_scene, sci_data_dir
from scenes import zoo
from scenes.zoo_captures import case, psnr

SAMPLE = zoo.sample(9, seed=41)  # every family panning, with a crossing object, and still


REAL_CHOOSE_START = coded_exposure.choose_start


def _per_frame_only(*args, **kwargs):
    choice = REAL_CHOOSE_START(*args, **kwargs)
    return choice._replace(chosen="tv", report={**choice.report, "start": "tv"})


def _psnr(c) -> tuple[float, dict]:
    result = engine.reconstruct(parse_spec({"model": c.model}), c.arrays)
    return psnr(result.array, c.truth), result.report.model


def test_the_held_out_start_beats_always_starting_from_per_frame_tv(monkeypatch) -> None:
    # the start's own effect: a still member's result is otherwise its reading whatever the
    # start (engine.systems.coded_exposure_still)
    monkeypatch.setattr(coded_exposure_still, "MOTION_Z", -np.inf)
    # and the panning candidate's (tests/engine/test_coded_exposure_panning.py): it replaces
    # the quality mode, whatever the start, on the sample's pans
    monkeypatch.setattr(coded_exposure, "_panning", lambda *a: [{"used": False, "tried": False}])
    chosen, per_frame, picks = [], [], []
    for member in SAMPLE:
        c = case("coded_exposure", member)
        score, model = _psnr(c)
        assert model["prior"] == f"gap_{model['start']}+nonlocal_lowrank"
        assert set(model["start_scores"]) == {"tv", "tv_3d", "tv_3d_time"}
        scores = model["start_scores"]
        if model["start"] != "tv_3d_time":  # the challenger needs more than the lowest score
            assert model["start"] == min(("tv", "tv_3d"), key=scores.get)
        chosen.append(score)
        picks.append(model["start"])
        with monkeypatch.context() as patch:
            patch.setattr(coded_exposure, "choose_start", _per_frame_only)
            per_frame.append(_psnr(c)[0])
    gains = np.asarray(chosen) - np.asarray(per_frame)
    # measured on this sample: 0.00 .. +7.70 dB, mean +1.45 (0.00 .. +4.41, mean +1.07 with the
    # first two starts alone; mean +1.96 with the third chosen by the plain minimum, which cost
    # SCI snapshots); 3-D TV chosen on 3 of 9, sparse changes in time on 2 (the crossing and
    # the still shapes); on scenes.simulate_coded_exposure seed 0 the choice of the first two
    # cost 1.13 dB
    assert {"tv", "tv_3d", "tv_3d_time"} <= set(picks)
    assert gains.min() >= -1.2, gains
    assert gains.mean() >= 0.95, gains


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


@pytest.mark.skipif(
    not (sci_data_dir() / "traffic48_cacti.mat").is_file(),
    reason=f"SCI reference data not found at {sci_data_dir()}",
)
def test_a_challenger_within_a_standard_error_leaves_the_best_start() -> None:
    """Traffic's second snapshot under the second public mask: the sparse-changes start scores
    lowest on the held-out measurements (0.0996 against GAP-TV's 0.1019) but within a standard
    error of the paired difference, and chosen there it cost the scene 1.2 dB; GAP-TV stands."""
    import jax.numpy as jnp

    from bench.sci_priors import load_second_mask, second_mask_scene
    from engine.operators.coded_exposure import CodedExposure
    from engine.systems.coded_exposure_start import Start, central_window, choose_start

    scene = second_mask_scene(load_scene("traffic48"), load_second_mask())
    y = jnp.asarray(scene["meas"][1:2] / 255.0, jnp.float32)
    window = central_window(y.shape)
    op = CodedExposure(jnp.asarray(scene["mask"][(slice(None), *window)], jnp.float32), 1)
    starts = {
        "tv": Start("tv_per_frame", 0.3, 5),
        "tv_3d": Start("tv_3d", 0.3, 10),
        "tv_3d_time": Start("tv_3d_time", coded_exposure.TIME_TV_WEIGHT, 10),
    }
    y = y[(slice(None), *window)]
    plain, report, *_ = choose_start(op, y, starts, 40)
    assert plain == "tv_3d_time"  # the lowest score
    chosen, report, *_ = choose_start(op, y, starts, 40, challengers=("tv_3d_time",))
    assert chosen == "tv"
    assert "standard error" in report["start_reason"]
