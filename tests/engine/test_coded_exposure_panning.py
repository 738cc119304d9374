"""coded_exposure's panning candidate (engine.systems.coded_exposure_panning): one snapshot of
a scene panning at one velocity is read as one moving image where it predicts held-out
measurements better than the chosen GAP start and than the quality mode itself (each of
several snapshots alone); a crossing object or a given weight keep the quality mode. Members of
no sample the candidate was checked on (zoo seeds 100, 11, 23, 77 and 31) but the one that made
the second verdict."""

from __future__ import annotations

import numpy as np
import pytest

import engine
import engine.systems.coded_exposure as coded_exposure
from api_schemas import parse_spec
from scenes import zoo
from scenes.zoo_captures import case, psnr
from tests.marks import PRECISIONS_FLOAT64_SLOW


def _run(member: zoo.Member, monkeypatch=None, **recon):
    c = case("coded_exposure", member)
    spec = parse_spec({"model": c.model, "recon": recon})
    if monkeypatch is None:
        return c, engine.reconstruct(spec, c.arrays)
    with monkeypatch.context() as patch:
        patch.setattr(coded_exposure, "_panning", lambda *a: [{"used": False, "tried": False}])
        return c, engine.reconstruct(spec, c.arrays)


@pytest.mark.parametrize("precision", PRECISIONS_FLOAT64_SLOW)
def test_a_panning_snapshot_is_read_as_one_moving_image(monkeypatch, precision: str) -> None:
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
    _, quality = _run(member, monkeypatch, precision=precision)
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
