"""coded_exposure, one snapshot: a still scene comes back as its own reading (snapshot / code
sum), a moving one as the reconstruction (engine.systems.coded_exposure_still).

The members are the still and panning members of zoo seed 11 (the threshold is a 3-sigma
convention; the still members' scores on seeds 23, 2027, 100 and 11 reached +2.7 at most); the
naive baseline is scenes.zoo_captures' held reading.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import engine
from api_schemas import parse_spec
from engine.auto.sure import reading_risk, sure_risk
from engine.harmonic_fill import harmonic_fill
from engine.systems import coded_exposure_still as still
from scenes import zoo
from scenes.zoo_captures import added_noise_sigma, case, psnr
from tests.marks import slow

SAMPLE = zoo.sample(9, seed=11)
STILL = [m for m in SAMPLE if m.motion == "static"]
PANS = [m for m in SAMPLE if m.motion == "translate" and m.speed >= 1]


def _run(member, recon=None):
    c = case("coded_exposure", member)
    spec = parse_spec({"model": c.model, "recon": recon or {}})
    return c, engine.reconstruct(spec, c.arrays)


def _reading(c, result) -> tuple[np.ndarray, np.ndarray]:
    """The snapshot over its code sum, and where it is a linear, observed pixel."""
    meas = c.arrays["measurements"][0].astype(np.float64)
    code = c.arrays["mask"].sum(0)
    level = result.report.model["saturation_level"]  # what the engine reads as clipped
    seen = (code > 0) & (meas < (np.inf if level is None else level))
    return np.where(seen, meas / np.maximum(code, 1e-30), 0.0), seen


@pytest.mark.parametrize(
    "member", zoo.sample(9, seed=11, noises=(0.0,))[6:8], ids=lambda m: m.label()
)
def test_a_noise_free_still_scene_is_its_reading_where_every_pixel_was_seen(member) -> None:
    assert member.motion == "static"  # the photograph and the shapes
    c, result = _run(member)
    report = result.report.model["still_scene"]
    assert report["used"] and max(report["motion_z"].values()) < still.MOTION_Z, report
    # no noise read (0 or a trace of the scene's own detail), and none taken out
    assert report["noise_sigma_estimate"]["sigma"] < 0.005
    assert not report.get("denoise", {}).get("used"), report
    reading, seen = _reading(c, result)
    for frame in result.array:
        np.testing.assert_allclose(frame[seen], reading[seen], rtol=1e-4, atol=1e-3)
    # never below the naive reading, which fills the unseen pixels with a flat value
    assert psnr(result.array, c.truth) >= psnr(c.baseline, c.truth) + 0.5
    # the test ran first and settled it: no reconstruction was run, and the pixels no
    # sub-frame saw are the harmonic fill of the reading around them
    assert result.report.solver.name == "still_reading" and result.report.solver.iterations == 0
    assert result.report.model["prior"].startswith("none")
    assert (~seen).any()
    filled = harmonic_fill(np.where(seen, reading, 0.0), seen)
    np.testing.assert_allclose(result.array[0][~seen], filled[~seen], rtol=1e-4, atol=1e-3)


@pytest.mark.parametrize(
    ("member", "precision"),
    [(m, "float32") for m in STILL] + [(STILL[1], "float64")],
    ids=lambda v: v if isinstance(v, str) else v.label(),
)
def test_a_noisy_still_scene_is_its_reading_denoised_at_its_own_noise_level(
    member, precision: str
) -> None:
    """Without a level the still reading estimates its noise (still_noise_sigma); measured on
    these members within 0.86-1.01 of the noise added, the result 0.7, 12.1 and 4.6 dB above
    the reading; the same in float64."""
    c, result = _run(member, {"precision": precision})
    assert result.array.dtype == np.dtype(precision)
    report = result.report.model["still_scene"]
    assert report["used"], report
    ratio = report["noise_sigma_estimate"]["sigma"] * c_scale(result) / added_noise_sigma(c)
    assert 0.75 <= ratio <= 1.25, ratio
    reading, seen = _reading(c, result)
    assert report["denoise"]["used"]
    held = np.repeat(np.where(seen, reading, result.array.mean(0))[None], 8, 0)
    assert psnr(result.array, c.truth) >= psnr(held, c.truth) + 0.3


def c_scale(result) -> float:
    """The engine's internal scale: the still estimate is on it."""
    return float(result.report.model["data_scale"])


@pytest.mark.parametrize("member", PANS, ids=lambda m: m.label())
def test_a_panning_scene_keeps_its_reconstruction(member) -> None:
    c, result = _run(member)
    report = result.report.model["still_scene"]
    assert not report["used"], report
    assert max(report["motion_z"].values()) >= still.MOTION_Z
    assert psnr(result.array, c.truth) >= psnr(c.baseline, c.truth) + 3.0


def test_the_motion_score_of_a_still_scene_does_not_depend_on_its_noise() -> None:
    """The reading's noise grows where fewer sub-frames open, and so does the raw centroid's
    spread: standardised within each code sum, noise alone does not read as motion."""
    rng = np.random.default_rng(3)
    mask = (rng.random((8, 48, 48)) < 0.5).astype(np.float64)
    scene = np.full((48, 48), 100.0)
    code = mask.sum(0)
    seen = code > 0
    scores = []
    for seed in range(6):
        noisy = scene * code + np.random.default_rng(seed).normal(0, 3.0, code.shape)
        reading = np.where(seen, noisy / np.maximum(code, 1), 0)
        scores.append(max(still.motion_scores(reading, mask, seen).values()))
    assert max(scores) < still.MOTION_Z, scores


def test_a_prior_asked_for_by_name_is_not_replaced() -> None:
    c, result = _run(STILL[0], {"prior": "tv"})
    report = result.report.model["still_scene"]
    assert not report["used"]
    assert "asked for by name" in report["reason"]
    reading = c.arrays["measurements"][0] / np.maximum(c.arrays["mask"].sum(0), 1)
    assert not np.allclose(result.array[0], reading, rtol=1e-3)


@pytest.mark.parametrize("member", STILL, ids=lambda m: m.label())
def test_a_given_noise_level_is_the_one_the_still_reading_is_denoised_at(member) -> None:
    c, _ = _run(member)
    _, aware = _run(member, {"noise_sigma": added_noise_sigma(c)})
    report = aware.report.model["still_scene"]
    assert report["used"], report
    assert "noise_sigma_estimate" not in report  # the lab's level, not an estimate
    risks = report["denoise"]["sure_by_denoiser"]
    assert report["denoise"]["denoiser"] == min(risks, key=risks.get)
    reading, seen = _reading(c, aware)
    held = np.repeat(np.where(seen, reading, aware.array.mean(0))[None], 8, 0)
    assert psnr(aware.array, c.truth) >= psnr(held, c.truth) + 0.3


def test_a_level_of_zero_keeps_the_reading_exact() -> None:
    c, result = _run(STILL[0], {"noise_sigma": 0.0})
    report = result.report.model["still_scene"]
    assert report["used"] and "denoise" not in report
    reading, seen = _reading(c, result)
    np.testing.assert_allclose(result.array[0][seen], reading[seen], rtol=1e-4, atol=1e-3)


def test_sure_tracks_the_true_risk_of_the_weighted_denoisers() -> None:
    """Each pixel's noise its own (sigma / code sum): SURE within 15 % of the reading's risk of
    the true one, for TV and the quadratic penalty, on a piecewise-constant image."""
    rng = np.random.default_rng(5)
    clean = np.kron(rng.uniform(0.2, 0.8, (6, 6)), np.ones((8, 8)))
    code = rng.integers(1, 9, clean.shape).astype(np.float64)
    sigma = 0.1
    noisy = clean + rng.normal(0.0, 1.0, clean.shape) * sigma / code
    where = np.ones(clean.shape, bool)
    per_pixel = sigma / code
    precision = jnp.asarray(code**2)
    reading = reading_risk(where, per_pixel)
    for penalty, weight in (("tv", 0.05), ("tv", 0.2), ("smooth", 0.3 * np.mean(code**2))):
        risk, image = sure_risk(
            lambda a, p=penalty, w=weight: still.weighted_denoise(
                jnp.asarray(a), precision, jnp.asarray(w), p
            ),
            noisy,
            where,
            per_pixel,
        )
        true = float(np.sum((image - clean) ** 2))
        assert abs(risk - true) < 0.15 * reading, (penalty, weight, risk, true, reading)


def test_several_snapshots_are_left_to_the_static_pixel_reading() -> None:
    rng = np.random.default_rng(0)
    mask = (rng.random((8, 32, 32)) < 0.5).astype(np.float32)
    scene = rng.random((32, 32)).astype(np.float32)
    meas = np.stack([(mask * scene).sum(0)] * 2)
    spec = parse_spec({"model": {"system": "coded_exposure"}, "recon": {"quality": "fast"}})
    result = engine.reconstruct(spec, {"measurements": meas, "mask": mask})
    report = result.report.model["still_scene"]
    assert not report["used"] and "more than one snapshot" in report["reason"]


def _peer_capture(mask: np.ndarray, member) -> tuple[dict, np.ndarray]:
    truth = zoo.video(member, 8, 48, 48) * 255
    meas = (truth * mask).sum(0)[None].astype(np.float32)
    return {"measurements": meas, "mask": mask.astype(np.float32)}, truth


def _still_report(arrays: dict) -> dict:
    spec = parse_spec({"model": {"system": "coded_exposure"}, "recon": {"quality": "fast"}})
    return engine.reconstruct(spec, arrays).report.model["still_scene"]


def test_other_labs_masks_keep_the_test_honest() -> None:
    """A calibrated mask (transmissions up to 2), one pattern translated a row a sub-frame
    (CACTI) and a 2 x 2 tile: the first two still read a still scene still and a pan as moving;
    the tile's shifts are the same code again, so it is not tested at all."""
    rng = np.random.default_rng(7)
    pan = next(m for m in SAMPLE if m.motion == "translate" and m.speed >= 1)
    calibrated = rng.uniform(0.0, 2.0, (8, 48, 48)) * (rng.random((8, 48, 48)) < 0.5)
    pattern = (rng.random((56, 48)) < 0.5).astype(np.float64)
    translated = np.stack([pattern[t : t + 48] for t in range(8)])
    for mask in (calibrated, translated):
        assert _still_report(_peer_capture(mask, STILL[0])[0])["used"]
        assert not _still_report(_peer_capture(mask, pan)[0])["used"]
    tile = np.tile((rng.random((8, 2, 2)) < 0.5).astype(np.float64), (1, 24, 24))
    report = _still_report(_peer_capture(tile, STILL[0])[0])
    assert not report["used"] and "repeats itself" in report["reason"]


def test_a_noise_free_texture_reads_no_noise() -> None:
    """White texture, the scene's own detail at its strongest: the slope of the high-pass
    energy against the noise it would carry stays within the noise of the class means (its z
    measured -1.6 to +1.8 on these 12 codes), so no noise is read."""
    scores = []
    for seed in range(12):
        rng = np.random.default_rng(seed)
        mask = (rng.random((8, 128, 128)) < 0.5).astype(np.float64)
        code = mask.sum(0)
        seen = code > 0
        reading = np.where(seen, (mask * rng.random((128, 128))).sum(0) / np.maximum(code, 1), 0)
        sigma, report = still.still_noise_sigma(reading, code, seen)
        scores.append(report["slope_z"])
        assert sigma == 0.0, (seed, report)
    assert max(np.abs(scores)) < 3.0, scores


@slow
@pytest.mark.parametrize("seed", [13])
def test_a_still_colour_snapshot_is_one_colour_image(seed: int) -> None:
    """model.bayer: the same test on each phase of the mosaic, pooled; a still scene becomes
    one colour image whose mask is the code sum (its own colour at each pixel exact, the
    colour TV giving the other two). Measured on colour seeds 10-13 (64 x 64, RGGB, 0 and 1 %
    noise): +1.3 to +7.3 dB over the reconstruction that reads it as a video; pans at 1 px
    read as moving (the test: seed 13)."""
    from unittest import mock

    from scenes.colour import colour_video, mosaic_capture

    spec = parse_spec({"model": {"system": "coded_exposure", "bayer": "RGGB"}})
    for speed in (0.0, 1.0):
        capture = mosaic_capture(colour_video(seed, 8, 64, speed=speed) * 255, "RGGB", seed)
        arrays = {"measurements": capture["measurements"], "mask": capture["mask"]}
        result = engine.reconstruct(spec, arrays)
        report = result.report.model["still_scene"]
        assert report["used"] is (speed == 0), report
        if speed == 0:
            assert np.allclose(result.array, result.array[:1], atol=1e-3)  # held
            with mock.patch.object(still, "MOTION_Z", -np.inf):
                video = engine.reconstruct(spec, arrays)
            truth = capture["ground_truth"]
            assert psnr(result.array, truth) >= psnr(video.array, truth) + 1.0


@pytest.mark.parametrize(
    ("seed", "noise", "precision"),
    [(11, 0.02, "float32"), (13, 0.02, "float64"), (11, 0.0, "float32")],
)
def test_a_noisy_still_colour_snapshot_is_denoised_at_its_own_noise_level(
    seed: int, noise: float, precision: str
) -> None:
    """The still mosaic's reading estimates its noise over its four 2 x 2 phases side by side
    and each phase is denoised by SURE before the colour image is made. Measured on colour
    seeds 10-17 (64 and 128 px, RGGB, 1 and 2 % noise): the noise read on 8 of 16 noisy
    captures (within -10 % to +65 %), +0.08 to +2.75 dB where it was, none lower; the other
    eight and every noise-free capture read none."""
    from unittest import mock

    from engine.systems import coded_exposure_colour as colour
    from scenes.colour import colour_video, mosaic_capture

    spec = parse_spec(
        {"model": {"system": "coded_exposure", "bayer": "RGGB"}, "recon": {"precision": precision}}
    )
    capture = mosaic_capture(colour_video(seed, 8, 64, speed=0.0) * 255, "RGGB", seed, noise)
    arrays = {"measurements": capture["measurements"], "mask": capture["mask"]}
    result = engine.reconstruct(spec, arrays)
    assert result.array.dtype == np.dtype(precision)
    report = result.report.model["still_scene"]
    estimate = report["noise_sigma_estimate"]["sigma"] * result.report.model["data_scale"]
    if noise == 0:
        assert estimate == 0 and "denoise" not in report, report
        return
    meas = capture["measurements"].astype(np.float64)
    truth_sigma = noise * np.sqrt(np.mean(meas**2))  # as mosaic_capture adds it
    assert abs(estimate / truth_sigma - 1) <= 0.25, (estimate, truth_sigma)
    assert report["denoise"]["used"], report
    with mock.patch.object(colour, "mosaic_noise_sigma", lambda *a: (0.0, {"sigma": 0.0})):
        kept = engine.reconstruct(spec, arrays)
    truth = capture["ground_truth"]
    assert psnr(result.array, truth) >= psnr(kept.array, truth) + 1.0
