"""single_pixel: the pattern generators exactly as documented, the fast operator, recovery."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import engine
from api_schemas import InputProblem
from api_schemas.systems.single_pixel import (
    DualScaleGenerator,
    PatternsGenerator,
    dual_scale_parts,
    dual_scale_patterns,
    hadamard_indices,
    low_resolution_signs,
)
from engine import runtime
from engine.operators.single_pixel import DualScalePatterns, HadamardPatterns, fwht
from engine.systems.single_pixel_video import preview_windows, previews
from scenes import simulate_single_pixel, simulate_single_pixel_video
from tests.marks import PRECISIONS_FLOAT64_SLOW

runtime.configure()


def _sylvester(n: int) -> np.ndarray:
    i = np.arange(n)
    bits = np.vectorize(lambda v: bin(v).count("1"))(i[:, None] & i[None, :])
    return (-1.0) ** bits


def test_fwht_is_the_sylvester_hadamard_matrix() -> None:
    v = np.random.default_rng(0).standard_normal((3, 64))
    np.testing.assert_allclose(np.asarray(fwht(jnp.asarray(v))), v @ _sylvester(64).T, atol=1e-10)


def test_hadamard_patterns_are_the_documented_ones() -> None:
    h, w, m = 4, 8, 12
    gen = PatternsGenerator(type="hadamard_scrambled", seed=7)
    rng = np.random.default_rng(7)  # the definition, spelled out again
    rows = np.concatenate([[0], 1 + rng.permutation(h * w - 1)[: m - 1]])
    cols = rng.permutation(h * w)
    expected = _sylvester(h * w)[rows][:, cols].reshape(m, h, w)
    got_rows, got_cols = hadamard_indices(gen, m, h * w)
    op = HadamardPatterns(got_rows, got_cols, 1, (h, w), np.float64)
    # the operator's rows, read back through its adjoint, are the patterns / sqrt(N)
    patterns = np.stack([np.asarray(op.adjoint(jnp.eye(m)[k])) for k in range(m)])
    np.testing.assert_allclose(patterns * np.sqrt(h * w), expected, atol=1e-12)
    assert np.all(expected[0] == 1)  # row 0, all ones, carries the mean


@pytest.mark.parametrize("precision", PRECISIONS_FLOAT64_SLOW)
@pytest.mark.parametrize(
    ("generator", "ratio", "bound"),
    [("hadamard_scrambled", 0.1, 23.0), ("rademacher", 0.25, 24.0)],  # measured 24.1, 26.2
)
def test_tv_recovers_the_image(generator, ratio, bound, precision) -> None:
    capture = simulate_single_pixel(ratio=ratio, generator=generator)
    gen = capture.pop("patterns_generator")
    spec = {
        "model": {"system": "single_pixel", "image_shape": [64, 64], "patterns_generator": gen},
        "recon": {"data_scale": 255.0, "precision": precision},
    }
    result = engine.reconstruct(spec, capture)
    assert result.array.shape == (64, 64) and result.array.dtype == np.dtype(precision)
    assert result.report.metrics.psnr > bound
    assert result.report.model["measurement_ratio"] == pytest.approx(ratio, abs=1e-3)


def test_uploaded_patterns_match_the_generator() -> None:
    capture = simulate_single_pixel(32, 32, ratio=0.25, generator="rademacher")
    gen = capture.pop("patterns_generator")
    m = capture["measurements"].shape[0]
    rng = np.random.default_rng(gen["seed"])
    patterns = (rng.integers(0, 2, size=(m, 32, 32)) * 2 - 1).astype(np.float32)
    base = {"system": "single_pixel", "image_shape": [32, 32]}
    a = engine.reconstruct({"model": {**base, "patterns_generator": gen}}, capture)
    b = engine.reconstruct({"model": base}, {**capture, "patterns": patterns})
    np.testing.assert_allclose(a.array, b.array, atol=1e-3 * 255)


@pytest.mark.parametrize(
    ("model", "inputs", "phrase"),
    [
        ({}, {"patterns": np.ones((9, 8, 8))}, r"patterns must be \(M, H, W\) = \(10, 8, 8\)"),
        ({}, {"patterns": np.full((10, 8, 8), 0.5)}, "patterns must be"),
        ({"frames": 3}, {"patterns": np.ones((10, 8, 8))}, "frames F = 3 does not divide the 10"),
        (
            {
                "image_shape": [6, 8],
                "patterns_generator": {"type": "hadamard_scrambled", "seed": 0},
            },
            {},
            "need N = H\\*W a power of two; 6x8 = 48",
        ),
        (
            {"patterns_generator": {"type": "rademacher", "seed": 0}},
            {"patterns": np.ones((10, 8, 8))},
            "give one or the other",
        ),
        ({}, {}, "patterns is missing"),
        (
            {"patterns_generator": {"type": "dual_scale", "seed": 0, "block": 3}},
            {},
            "dual_scale block b = 3 must be even and divide the image 8x8",
        ),
        (
            {"frames": 2, "patterns_generator": {"type": "dual_scale", "seed": 0, "block": 2}},
            {},
            "10 measurements but dual_scale block 2 has N_L = 16",
        ),
        (
            {"frames": 2, "video": "flow", "patterns_generator": {"type": "rademacher", "seed": 0}},
            {},
            "video: flow \\(CS-MUVI\\) needs patterns_generator dual_scale",
        ),
    ],
)
def test_bad_input_is_refused_with_a_sentence(model, inputs, phrase) -> None:
    spec = {"model": {"system": "single_pixel", "image_shape": [8, 8], **model}}
    with pytest.raises(InputProblem, match=phrase):
        engine.reconstruct(spec, {"measurements": np.ones(10), **inputs})


def test_wavelet_prior_and_windows_of_frames() -> None:
    capture = simulate_single_pixel(ratio=0.25, generator="hadamard_scrambled")
    gen = capture.pop("patterns_generator")
    base = {"system": "single_pixel", "image_shape": [64, 64], "patterns_generator": gen}
    spec = {"model": {**base, "prior": "wavelet"}, "recon": {"data_scale": 255.0}}
    wavelet = engine.reconstruct(spec, capture)
    assert wavelet.report.metrics.psnr > 21.0  # measured 23.3 (TV: 27.2)
    # two windows of the same still scene: two frames, each from half the measurements
    # (Rademacher: every pattern sees the mean; in a Hadamard sequence only window 0 has row 0)
    capture = simulate_single_pixel(ratio=0.5, generator="rademacher")
    gen = capture.pop("patterns_generator")
    truth = np.stack([capture["ground_truth"]] * 2)
    two = engine.reconstruct(
        {
            "model": {**base, "patterns_generator": gen, "frames": 2},
            "recon": {"data_scale": 255.0},
        },
        {"measurements": capture["measurements"], "ground_truth": truth},
    )
    assert two.array.shape == (2, 64, 64)
    assert two.report.model["measurements_per_frame"] == 1024
    assert two.report.metrics.psnr > 24.0  # measured 26.8 dB


def test_dual_scale_patterns_are_the_documented_ones() -> None:
    h, w, m, b = 8, 16, 40, 4
    gen = DualScaleGenerator(type="dual_scale", seed=5, block=b)
    rng = np.random.default_rng(5)  # the definition, spelled out again
    n_low = (h // b) * (w // b)
    rows, cols = rng.permutation(n_low), rng.permutation(n_low)
    codes = np.ones((2 * b * b, b * b), int)
    for code in codes:
        code[rng.permutation(b * b)[: b * b // 4]] = -1
    choice = rng.integers(0, 2 * b * b, size=(m, n_low))
    had = _sylvester(n_low)
    expected = np.empty((m, h, w))
    for k in range(m):
        for i in range(h // b):
            for j in range(w // b):
                low = had[rows[k % n_low], cols[i * (w // b) + j]]
                fine = codes[choice[k, i * (w // b) + j]].reshape(b, b)
                expected[k, i * b : (i + 1) * b, j * b : (j + 1) * b] = low * fine
    np.testing.assert_array_equal(dual_scale_patterns(gen, m, (h, w)), expected)
    # every block of every pattern sums to +-b*b/2: the low-resolution part survives binning
    sums = expected.reshape(m, h // b, b, w // b, b).sum(axis=(2, 4))
    assert np.all(np.abs(sums) == b * b / 2)
    # and the operator that never forms the patterns applies exactly these, per window
    parts = dual_scale_parts(gen, m, (h, w))
    op = DualScalePatterns(
        low_resolution_signs(parts, m), parts["codes"], parts["choice"], b, 2, (h, w), np.float64
    )
    video = np.random.default_rng(1).random((2, h, w))
    window = np.arange(m) // (m // 2)
    direct = np.einsum("mhw,mhw->m", expected, video[window]) / np.sqrt(h * w)
    np.testing.assert_allclose(np.asarray(op.forward(jnp.asarray(video))), direct, atol=1e-12)


def test_previews_are_the_block_means_exactly() -> None:
    # a video constant on each b x b block: the fine codes add nothing, so each frame's
    # N_L-measurement least squares returns its block means to rounding
    h, w, b, frames, per = 16, 32, 4, 3, 40
    gen = DualScaleGenerator(type="dual_scale", seed=2, block=b)
    means = np.random.default_rng(3).random((frames, h // b, w // b))
    video = np.repeat(np.repeat(means, b, axis=1), b, axis=2)
    parts = dual_scale_parts(gen, frames * per, (h, w))
    low = low_resolution_signs(parts, frames * per)
    op = DualScalePatterns(low, parts["codes"], parts["choice"], b, frames, (h, w), np.float64)
    # previews need each window's N_L = 32 measurements inside that window's frame
    assert all(
        start >= t * per and stop <= (t + 1) * per
        for t, (start, stop) in enumerate(preview_windows(op))
    )
    raw = np.asarray(op.forward(jnp.asarray(video))) / op.scale
    np.testing.assert_allclose(previews(op, raw), means, atol=1e-12)


def test_cs_muvi_video_beats_frame_by_frame() -> None:
    # float32 only: float64 runs the same flow recovery on the smaller video below
    precision = "float32"
    # 32x64x16, 128 dual-scale measurements per frame (6.25%), previews 8x16 (at 64x64, twice
    # the time in the suite: 29.75 against 25.82 dB)
    capture = simulate_single_pixel_video(32, 64, frames=16, per_frame=128, block=4)
    gen = capture.pop("patterns_generator")
    model = {"system": "single_pixel", "image_shape": [32, 64], "frames": 16}
    results = {}
    # frame by frame at its better TV weight at 64x64 (2e-3: 25.82 dB; the still-image 8e-3:
    # 25.47)
    for video, recon in (("flow", {}), ("independent", {"weight": 2e-3})):
        spec = {
            "model": {**model, "patterns_generator": gen, "video": video},
            "recon": {"data_scale": 255.0, "precision": precision, **recon},
        }
        results[video] = engine.reconstruct(spec, capture)
    flow, alone = results["flow"].report, results["independent"].report
    assert results["flow"].array.shape == (16, 32, 64)
    assert results["flow"].array.dtype == np.dtype(precision)
    assert np.all(np.isfinite(results["flow"].array))
    assert flow.model["video"]["method"].startswith("CS-MUVI")
    assert len(flow.model["video"]["rounds"]) == 4
    assert alone.model["video"] == "each window recovered on its own"
    assert flow.metrics.psnr > alone.metrics.psnr + 3.0  # measured 28.80 against 25.22


@pytest.mark.parametrize("precision", PRECISIONS_FLOAT64_SLOW)
def test_cs_muvi_with_the_wavelet_prior_couples_the_flow_quadratically(precision: str) -> None:
    capture = simulate_single_pixel_video(32, 32, frames=6, per_frame=128, block=4)
    gen = capture.pop("patterns_generator")
    model = {"system": "single_pixel", "image_shape": [32, 32], "frames": 6, "prior": "wavelet"}
    psnr = {}
    for video in ("flow", "independent"):
        spec = {
            "model": {**model, "patterns_generator": gen, "video": video},
            "recon": {"data_scale": 255.0, "precision": precision},
        }
        result = engine.reconstruct(spec, capture)
        assert result.array.dtype == np.dtype(precision)
        psnr[video] = result.report.metrics.psnr
        if video == "flow":
            assert result.report.model["video"]["coupling"].startswith("quadratic")
    assert psnr["flow"] > psnr["independent"] + 1.0  # measured 23.91 against 22.22
