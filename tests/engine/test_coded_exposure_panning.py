"""coded_exposure's panning candidate (engine.systems.coded_exposure_panning): one snapshot of
a scene panning at one velocity is read as one moving image where it predicts held-out
measurements better than the chosen GAP start and than the quality mode itself (or, than
the quality mode by less, where it explains its own measurements; each of several snapshots
alone); a crossing object or a given weight keep the quality mode. Members of
no sample the candidate was checked on (zoo seeds 100, 11, 23, 77 and 31) but the one that made
the second verdict."""

from __future__ import annotations

import numpy as np
import pytest

import engine
import engine.systems.coded_exposure as coded_exposure
import engine.systems.coded_exposure_panning as panning
from api_schemas import parse_spec
from scenes import zoo
from scenes.zoo_captures import case, psnr
from tests.marks import PRECISIONS_FLOAT64_SLOW


def _run(member: zoo.Member, without_pan: bool = False, **recon):
    """The member's capture reconstructed; without_pan: with the panning candidate left out."""
    c = case("coded_exposure", member)
    spec = parse_spec({"model": c.model, "recon": recon})
    if not without_pan:
        return c, engine.reconstruct(spec, c.arrays)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(coded_exposure, "_panning", lambda *a: [{"used": False, "tried": False}])
        return c, engine.reconstruct(spec, c.arrays)


@pytest.mark.parametrize("precision", PRECISIONS_FLOAT64_SLOW)
def test_a_panning_snapshot_is_read_as_one_moving_image(precision: str) -> None:
    member = zoo.Member("natural", "translate", 1.5, 60.0, 0.01, seed=44)
    c, result = _run(member, precision=precision)
    pan = result.report.model["global_translation"]
    assert pan["used"], pan["reason"]
    angle = np.deg2rad(member.direction_deg)
    truth = member.speed * np.array([np.sin(angle), np.cos(angle)])
    # measured: (1.34, 0.74) px a sub-frame against (1.30, 0.75)
    assert np.linalg.norm(np.asarray(pan["velocity_px"]) - truth) < 0.3, pan["velocity_px"]
    assert pan["z"] < -2 and pan["z_against_quality"] < 0
    assert result.report.model["prior"].startswith("one image moving at a constant velocity")
    assert np.all(np.isfinite(result.array)) and result.array.shape == c.truth.shape
    _, quality = _run(member, without_pan=True, precision=precision)
    # measured 23.71 dB against the quality mode's 18.53
    assert psnr(result.array, c.truth) >= psnr(quality.array, c.truth) + 3.0


def test_a_crossing_object_keeps_the_quality_mode() -> None:
    _, result = _run(zoo.Member("shapes", "object", 1.0, 45.0, 0.01, seed=32))
    pan = result.report.model["global_translation"]
    assert pan["tried"] and not pan["used"], pan["reason"]
    assert result.report.model["prior"].endswith("+nonlocal_lowrank")


def test_the_quality_mode_is_kept_where_it_predicts_better_than_the_pan() -> None:
    # zoo seed 11's noise-free smooth pan: the pan beats the start (z -4.6) but the quality
    # mode predicts better still (z +5.4) and ends 9.8 dB higher (+34.4 over the held reading)
    _, result = _run(zoo.sample(18, seed=11)[11])
    pan = result.report.model["global_translation"]
    assert pan["tried"] and pan["z"] < -2 and pan["z_against_quality"] > 0, pan["reason"]
    assert not pan["used"] and "but not than the quality mode itself" in pan["reason"]


def test_a_pan_the_hold_out_cannot_tell_is_used_where_it_explains_its_measurements() -> None:
    # a member outside the samples EXPLAINS_MISFIT was fitted on: the held-out tenth leans to
    # the pan by too little to pass (measured z -1.00 against the quality mode) but the pan
    # explains the measurements it was fitted to within 0.0075 of their norm
    member = zoo.Member("shapes", "translate", 1.0, 250.0, 0.01, seed=72)
    c, result = _run(member)
    pan = result.report.model["global_translation"]
    assert -2 < pan["z_against_quality"] < 0, pan["reason"]
    assert pan["fitted_misfit"] <= panning.EXPLAINS_MISFIT, pan["fitted_misfit"]
    assert pan["used"] and "so the pan is used" in pan["reason"], pan["reason"]
    _, quality = _run(member, without_pan=True)
    # measured 32.39 dB against the quality mode's 27.34
    assert psnr(result.array, c.truth) >= psnr(quality.array, c.truth) + 3.0


def _judged(z_sign: float, misfit: float) -> dict:
    """The second verdict on made-up held-out errors: the pan's lower (z_sign -1) or higher
    (+1) than the quality mode's by a little, at a given misfit on its own measurements."""
    rng = np.random.default_rng(0)
    quality = rng.random(200)
    pan_squared = quality + z_sign * 0.05 * rng.random(200) + 0.3 * rng.standard_normal(200)
    pan = {"reason": "r", "squared": pan_squared, "fitted_misfit": misfit}
    y = np.zeros((1, 20, 10))
    held = np.ones(y.shape, bool)
    split = panning.HeldOut(held, np.zeros(y.shape), np.ones(y.shape))
    return panning.against_quality(pan, np.sqrt(quality).reshape(y.shape), y, split)


@pytest.mark.parametrize(
    ("z_sign", "misfit", "used"),
    [(-1.0, 0.01, True), (-1.0, 0.034, False), (1.0, 0.01, False)],
)
def test_the_second_verdict_takes_a_close_pan_only_where_it_explains_its_data(
    z_sign: float, misfit: float, used: bool
) -> None:
    judged = _judged(z_sign, misfit)
    assert -2 < judged["z_against_quality"] < 2, judged["z_against_quality"]
    assert np.sign(judged["z_against_quality"]) == z_sign
    assert judged["used"] is used, judged["reason"]


@pytest.mark.parametrize(
    ("recon", "why"),
    [({"weight": 0.3}, "recon.prior or recon.weight given"), ({"time_budget_s": 60}, "budget")],
)
def test_the_candidate_is_not_tried_where_an_option_says_otherwise(recon, why) -> None:
    _, result = _run(zoo.Member("natural", "translate", 1.5, 60.0, 0.01, seed=44), **recon)
    pan = result.report.model["global_translation"]
    assert not pan["tried"] and why in pan["reason"], pan["reason"]


def _snapshots(*members: zoo.Member, frames: int = 8, size: int = 48):
    """Consecutive snapshots under one code: each member's video (a pan's continues)."""
    rng = np.random.default_rng(5)
    videos = [zoo.video(m, frames, size, size) * 255 for m in members]
    mask = (rng.random((frames, size, size)) < 0.5).astype(np.float32)
    meas = [
        zoo.add_noise((v * mask).sum(0), m.noise, rng) for v, m in zip(videos, members, strict=True)
    ]
    arrays = {"measurements": np.stack(meas).astype(np.float32), "mask": mask}
    return np.concatenate(videos), arrays


def test_each_of_several_snapshots_is_tried_as_its_own_pan() -> None:
    # a pan (seed 44) as two snapshots of 8 sub-frames, and a pan beside a crossing object
    member = zoo.Member("natural", "translate", 1.5, 60.0, 0.01, seed=44)
    video = zoo.video(member, 16, 48, 48) * 255
    rng = np.random.default_rng(member.seed)
    mask = (rng.random((8, 48, 48)) < 0.5).astype(np.float32)
    meas = [zoo.add_noise((video[k * 8 : (k + 1) * 8] * mask).sum(0), 0.01, rng) for k in (0, 1)]
    arrays = {"measurements": np.stack(meas).astype(np.float32), "mask": mask}
    auto = engine.reconstruct(parse_spec({"model": {"system": "coded_exposure"}}), arrays)
    named = parse_spec(
        {"model": {"system": "coded_exposure"}, "recon": {"prior": "nonlocal_lowrank"}}
    )
    quality = engine.reconstruct(named, arrays)
    pan = auto.report.model["global_translation"]
    assert pan["replaced_snapshots"] == [0, 1], pan["reason"]
    assert "one panning image each" in auto.report.model["prior"]
    # measured 25.36 against 18.52 dB (each snapshot alone through auto: 24.75 and 26.57)
    assert psnr(auto.array, video) >= psnr(quality.array, video) + 4.0

    obj = zoo.Member("shapes", "object", 2.0, 300.0, 0.01, seed=48)
    truth, arrays = _snapshots(member, obj)
    auto = engine.reconstruct(parse_spec({"model": {"system": "coded_exposure"}}), arrays)
    quality = engine.reconstruct(named, arrays)
    assert auto.report.model["global_translation"]["replaced_snapshots"] == [0]
    np.testing.assert_array_equal(auto.array[8:], quality.array[8:])  # the object's: as it was
    # measured 24.24 against 18.59 dB on the pan's snapshot
    assert psnr(auto.array[:8], truth[:8]) >= psnr(quality.array[:8], truth[:8]) + 3.0
