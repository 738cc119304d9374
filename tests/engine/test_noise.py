"""Noise (issue 16 item 7): `noise_sigma: "estimate"` reads the noise level from the capture,
and the quality mode given a level weighs the data against its denoiser instead of fitting the
noise. A family of zoo scenes at 1 % and 3 % noise; no constant here was fitted on it (the
estimator's window and quartile were chosen on seed 51; this is seed 61)."""

from __future__ import annotations

import numpy as np
import pytest

import engine
import engine.systems.coded_exposure as coded_exposure
from api_schemas import InputProblem, parse_spec
from engine.noise_estimate import estimate_coded_noise
from scenes import zoo
from scenes.zoo_captures import psnr


def _capture(member: zoo.Member, size: int):
    rng = np.random.default_rng(member.seed)
    truth = zoo.video(member, 8, size, size) * 255
    mask = (rng.random(truth.shape) < 0.5).astype(np.float32)
    clean = (truth * mask).sum(0)[None]
    meas = zoo.add_noise(clean, member.noise, rng).astype(np.float32)
    return truth, mask, meas, member.noise * float(np.sqrt(np.mean(clean**2)))


@pytest.mark.parametrize("noise", [0.01, 0.03])
def test_the_estimate_is_close_where_the_scene_is_smooth_and_never_low(noise: float) -> None:
    for member in zoo.sample(6, seed=61, noises=(noise,)):
        _, mask, meas, sigma = _capture(member, 128)
        estimate, how = estimate_coded_noise(meas, mask, np.ones(meas.shape, bool))
        ratio = estimate / sigma
        # A photograph's fine texture is indistinguishable from noise in one coded snapshot: it
        # is read as noise, an upper bound (measured on this seed up to 13x at 1 %, 4.5x at 3 %,
        # on a still gravel-like crop); smooth scenes and shapes within 5 %.
        high = 15.0 if member.family == "natural" else 1.1
        assert 0.9 <= ratio <= high, (member.label(), ratio)
        assert "windows" in how


def test_a_noise_free_capture_of_flat_shapes_estimates_no_noise() -> None:
    member = zoo.sample(3, seed=61, noises=(0.0,))[1]  # shapes
    _, mask, meas, _ = _capture(member, 64)
    estimate, _ = estimate_coded_noise(meas, mask, np.ones(meas.shape, bool))
    assert estimate < 1e-3 * float(meas.std())


def _psnr(arrays: dict, truth: np.ndarray, **recon) -> float:
    spec = parse_spec({"model": {"system": "coded_exposure"}, "recon": recon})
    return psnr(engine.reconstruct(spec, arrays).array, truth)


def test_the_quality_mode_aware_of_the_noise_beats_fitting_it(monkeypatch) -> None:
    """3 % noise: the noise-aware quality mode (the level estimated) against the noise-blind one
    on every member. Measured at 48 x 48: -0.08 to +4.97 dB (median +0.80), both runs reading
    the crossing photograph still (engine.systems.coded_exposure_still) and denoising that
    reading alike, at its own noise estimate; -2.77 to +4.97 (median +0.80) before; -0.06 to +5.5
    (median +0.69) before the start with sparse changes in time, which lifted the crossing
    photograph from 20.5 to 28.8 dB blind and from 20.8 to 26.0 aware: there the estimate, an
    upper bound on a photograph's texture, now costs the most. Against PDHG-TV (what auto ran
    before; 20 solves a capture) in the bench: python -m bench real_captures."""
    # the quality mode's own: the panning candidate (coded_exposure_panning), which takes no
    # noise level, replaces it on this sample's three pans in both runs alike
    monkeypatch.setattr(coded_exposure, "_panning", lambda *a: [{"used": False, "tried": False}])
    gains = []
    for member in zoo.sample(6, seed=61, noises=(0.03,)):
        truth, mask, meas, _ = _capture(member, 48)
        arrays = {"measurements": meas, "mask": mask}

        blind, aware = _psnr(arrays, truth), _psnr(arrays, truth, noise_sigma="estimate")
        gains.append(aware - blind)
    # the estimate is an upper bound on textured photographs: there it can smooth
    assert min(gains) >= -3.2 and np.median(gains) >= 0.5, gains


def test_the_estimate_is_reported_and_refused_where_not_made() -> None:
    member = zoo.sample(2, seed=61, noises=(0.02,))[1]  # shapes
    _, mask, meas, sigma = _capture(member, 48)
    spec = parse_spec(
        {
            "model": {"system": "coded_exposure"},
            "recon": {"noise_sigma": "estimate", "prior": "tv", "solver": "gap"},
        }
    )
    model = engine.reconstruct(spec, {"measurements": meas, "mask": mask}).report.model
    assert 0.9 * sigma <= model["noise_sigma"] <= 1.1 * sigma
    assert model["noise_sigma_reason"].startswith("estimate: in each")
    with pytest.raises(InputProblem, match="'estimate' is for coded_exposure"):
        parse_spec({"model": {"system": "structured_light"}, "recon": {"noise_sigma": "estimate"}})
