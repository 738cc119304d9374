"""Clipped and bad measurements (issue 16 items 4 and 5), on a family of zoo scenes: a clipped
value becomes a bound (the truth is at least the clip level), a bad pixel leaves the data term;
captures without the defect are left alone."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from api_schemas import InputProblem, parse_spec
from scenes import zoo
from scenes.zoo_captures import case, psnr

MEMBERS = zoo.sample(6, seed=31)  # every family, panning and a crossing object, 0-2 % noise
CLIPPED_QUANTILE = 0.985  # 1.5 % of the measurements saturate


def _capture(member: zoo.Member) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(member.seed)
    truth = zoo.video(member, 8, 48, 48) * 255
    mask = (rng.random(truth.shape) < 0.5).astype(np.float32)
    meas = zoo.add_noise((truth * mask).sum(0), member.noise, rng)[None].astype(np.float32)
    return truth, mask, meas


def _psnr(truth, arrays, **recon) -> tuple[float, dict]:
    spec = parse_spec({"model": {"system": "coded_exposure"}, "recon": {"prior": "tv", **recon}})
    result = engine.reconstruct(spec, arrays)
    return psnr(result.array, truth), result.report.model


def test_clipped_captures_come_within_reach_of_unclipped_ones() -> None:
    losses, gains = {}, {}
    for member in MEMBERS:
        truth, mask, meas = _capture(member)
        level = float(np.quantile(meas, CLIPPED_QUANTILE))
        clipped = np.minimum(meas, level)
        unclipped, model = _psnr(truth, {"measurements": meas, "mask": mask})
        assert model["saturated_pixels"] == 0, model["saturation_reason"]  # no false alarm
        ours, model = _psnr(truth, {"measurements": clipped, "mask": mask})
        # every clipped value, and those within the 0.5 % band below it that auto also takes
        assert model["saturated_pixels"] == np.count_nonzero(clipped >= level * 0.995)
        linear, _ = _psnr(truth, {"measurements": clipped, "mask": mask}, saturation_level=None)
        losses[member.label()] = unclipped - ours
        gains[member.label()] = ours - linear
    # measured (seed 31, 48x48): losses -0.01 to +0.19 dB but 1.85 on a panning photograph
    # whose clipped pixels fill a wide bright region, 1.5 times the level on average (there the
    # bound alone cannot say how bright; with the bound's push not accumulated: 2.31, and 0.28
    # on the next worst); gains over taking the clipped values as linear +0.3 to +5.3 dB
    assert max(losses.values()) <= 2.1, losses
    assert np.median(list(losses.values())) <= 0.5, losses
    assert min(gains.values()) >= 0.0 and np.median(list(gains.values())) >= 0.5, gains


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_gap_ends_with_every_clipped_measurement_at_or_above_its_level(precision: str) -> None:
    """A clipped value is a bound that accelerated GAP keeps like its equations: its push up
    is accumulated while the fit sits below the level (a dual that never goes negative), so the
    denoiser's pull does not leave the fit under it. With the push not accumulated, the
    panning photograph's fit sat at 0.88-0.99 of the level on 8 of its 35 clipped pixels."""
    _, mask, meas = _capture(MEMBERS[0])
    level = float(np.quantile(meas, CLIPPED_QUANTILE))
    clipped = np.minimum(meas, level)
    spec = parse_spec(
        {"model": {"system": "coded_exposure"}, "recon": {"prior": "tv", "precision": precision}}
    )
    result = engine.reconstruct(spec, {"measurements": clipped, "mask": mask})
    assert result.array.dtype == np.dtype(precision)
    fitted = (np.asarray(result.array, np.float64) * mask).sum(axis=0)
    at_level = clipped[0] >= level * (1 - 5e-3)  # what auto takes as clipped
    assert at_level.sum() == result.report.model["saturated_pixels"]
    assert fitted[at_level].min() >= 0.995 * level, np.sort(fitted[at_level] / level)[:8]


def test_a_given_level_is_used_and_reported() -> None:
    truth, mask, meas = _capture(MEMBERS[0])
    level = float(np.quantile(meas, 0.99))
    _, model = _psnr(truth, {"measurements": meas, "mask": mask}, saturation_level=level)
    assert model["saturation_level"] == level
    assert model["saturated_pixels"] == np.count_nonzero(meas >= level)
    assert model["saturation_reason"] == "given by recon.saturation_level"


@pytest.mark.parametrize("member", MEMBERS[:3], ids=lambda m: m.label())
def test_bad_pixels_leave_the_data_term(member: zoo.Member) -> None:
    truth, mask, meas = _capture(member)
    bad = np.random.default_rng(member.seed + 1).random(meas.shape[1:]) < 0.015
    hot = np.where(bad[None], 3 * meas.max(), meas).astype(np.float32)
    clean, _ = _psnr(truth, {"measurements": meas, "mask": mask}, saturation_level=None)
    ignored, _ = _psnr(truth, {"measurements": hot, "mask": mask}, saturation_level=None)
    ours, model = _psnr(
        truth, {"measurements": hot, "mask": mask, "bad_pixels": bad}, saturation_level=None
    )
    assert model["bad_pixels"] == np.count_nonzero(bad)
    assert ours >= clean - 0.5 and ours >= ignored + 5.0, (clean, ignored, ours)
    none_bad = np.zeros_like(bad)
    same, _ = _psnr(
        truth, {"measurements": meas, "mask": mask, "bad_pixels": none_bad}, saturation_level=None
    )
    assert same == clean  # a sensor without bad pixels: exactly the plain result


def test_p2c2_honours_both() -> None:
    c = case("p2c2", MEMBERS[0])
    meas = c.arrays["measurements"]
    bad = np.random.default_rng(0).random(meas.shape[1:]) < 0.015
    arrays = {**c.arrays, "measurements": np.where(bad[None], 3 * meas.max(), meas)}
    out = {}
    for name, extra in [("without", {}), ("with", {"bad_pixels": bad})]:
        spec = parse_spec({"model": c.model, "recon": {"saturation_level": None}})
        result = engine.reconstruct(spec, {**arrays, **extra})
        out[name] = psnr(result.array, c.truth)
    assert out["with"] >= out["without"] + 5.0, out
    assert result.report.model["bad_pixels"] == np.count_nonzero(bad)


def test_the_options_are_refused_where_not_modelled() -> None:
    with pytest.raises(InputProblem, match="saturation_level is for coded_exposure and p2c2"):
        parse_spec(
            {
                "model": {"system": "multi_exposure", "blur_lengths_px": [3, 5]},
                "recon": {"saturation_level": 200},
            }
        )
    spec = parse_spec({"model": {"system": "coded_exposure"}})
    with pytest.raises(InputProblem, match=r"bad_pixels has shape \[4, 4\] but the sensor's"):
        engine.reconstruct(
            spec,
            {
                "measurements": np.ones((1, 8, 8), np.float32),
                "mask": np.ones((2, 8, 8), np.float32),
                "bad_pixels": np.zeros((4, 4), bool),
            },
        )


@pytest.mark.parametrize("prior", ["tv", "auto"])
def test_what_a_bad_pixel_reads_does_not_reach_the_result(prior: str) -> None:
    # a hot pixel and a dead one carry no data: not in the fit, and not in GAP's start A^T y
    # either (which put a hot pixel's value in the start and left only the prior to undo it)
    _, mask, meas = _capture(MEMBERS[1])
    bad = np.random.default_rng(5).random(meas.shape[1:]) < 0.015
    results = []
    for reading in (3 * meas.max(), 0.0):
        arrays = {"measurements": np.where(bad[None], reading, meas), "mask": mask}
        spec = parse_spec(
            {
                "model": {"system": "coded_exposure"},
                "recon": {"prior": prior, "saturation_level": None, "data_scale": 255.0},
            }
        )
        results.append(engine.reconstruct(spec, {**arrays, "bad_pixels": bad}).array)
    np.testing.assert_allclose(results[0], results[1], rtol=0, atol=1e-3 * 255)
