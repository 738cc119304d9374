"""engine.deblur.deconvolve_unknown_boundary: only the recorded pixels are data."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from engine import deblur
from engine.operators.multi_exposure import blur, box_otf
from scenes.zoo_captures import motion_blurred

LENGTHS = (5.0, 9.0, 14.0)


def _frames(seed: int, size: int = 48, direction: float = 20.0):
    """Frames of a scene that goes on past their border, the scene and the padding used."""
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(seed)
    margin = int(max(LENGTHS)) + 8
    canvas = gaussian_filter(rng.random((size + 2 * margin, size + 2 * margin)), 1.0)
    canvas += (np.add.outer(np.arange(canvas.shape[0]), np.arange(canvas.shape[1])) % 17 < 8) * 0.5
    frames = motion_blurred(canvas, LENGTHS, direction, np.zeros(3), margin)
    frames = frames + rng.normal(0, 0.003, frames.shape)
    pad = int(np.ceil(max(LENGTHS) / 2)) + 8
    return frames.astype(np.float32), canvas[margin:-margin, margin:-margin], pad, direction


def _psnr(x, truth) -> float:
    return float(10 * np.log10(np.max(truth) ** 2 / np.mean((np.asarray(x) - truth) ** 2)))


@pytest.mark.parametrize("prior", ["tv", "l2"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fitting_only_the_recorded_pixels_beats_fitting_the_reflected_padding(prior, seed):
    frames, truth, pad, direction = _frames(seed)
    padded = deblur.pad_frames(jnp.asarray(frames), pad)
    otf = box_otf(padded.shape[1:], jnp.asarray(LENGTHS, jnp.float32), direction, jnp.float32)
    weight = 1e-3 if prior == "tv" else 1e-2
    if prior == "tv":
        reflected, _ = deblur.tv_deconvolve(padded, otf, weight, 200)
    else:
        reflected = deblur.tikhonov(padded, otf, jnp.asarray(weight, jnp.float32))
    unknown, trace = deblur.deconvolve_unknown_boundary(padded, otf, weight, pad, prior, 200)
    crop = (slice(pad, -pad), slice(pad, -pad))
    assert bool(jnp.all(jnp.isfinite(unknown)))
    assert trace.solver == f"admm_{prior}_unknown_boundary"
    # measured +11.2 to +11.7 dB (TV) and +4.1 to +4.7 (l2) on these three scenes
    assert _psnr(np.asarray(unknown)[crop], truth) > _psnr(np.asarray(reflected)[crop], truth) + 2.0


def test_with_no_padding_l2_reaches_the_closed_form_tikhonov_objective():
    """Every pixel data (no padding): the l2 ADMM solves Tikhonov's problem. Its objective is
    at most the Fourier closed form's, which is exact only where the transfer function is
    Hermitian (box_otf is not at the Nyquist bins of an even grid), and the two agree."""
    frames, _, _, direction = _frames(3)
    data = jnp.asarray(frames)
    otf = box_otf(data.shape[1:], jnp.asarray(LENGTHS, jnp.float32), direction, jnp.float32)
    weight = 1e-2

    def objective(x) -> float:
        smooth = sum(float(jnp.sum(g**2)) for g in deblur._gradient(x))
        return float(jnp.sum((blur(x, otf) - data) ** 2)) + weight * smooth

    exact = deblur.tikhonov(data, otf, jnp.asarray(weight, jnp.float32))
    admm, _ = deblur.deconvolve_unknown_boundary(data, otf, weight, 0, "l2", 400)
    assert objective(admm) <= objective(exact) * (1 + 1e-4)
    assert float(jnp.linalg.norm(admm - exact) / jnp.linalg.norm(exact)) < 0.01


def test_the_recorded_pixels_are_fitted_to_the_noise():
    frames, _, pad, direction = _frames(4)
    padded = deblur.pad_frames(jnp.asarray(frames), pad)
    otf = box_otf(padded.shape[1:], jnp.asarray(LENGTHS, jnp.float32), direction, jnp.float32)
    x, _ = deblur.deconvolve_unknown_boundary(padded, otf, 1e-5, pad, "l2", 400)
    miss = np.asarray(blur(x, otf) - padded)[:, pad:-pad, pad:-pad]
    assert np.sqrt(np.mean(miss**2)) < 0.01  # the noise is 0.003, the frames' rms about 0.6


def test_an_unknown_prior_is_refused():
    frames, _, _, direction = _frames(0)
    otf = box_otf(frames.shape[1:], jnp.asarray(LENGTHS, jnp.float32), direction, jnp.float32)
    with pytest.raises(ValueError, match="unknown prior"):
        deblur.deconvolve_unknown_boundary(jnp.asarray(frames), otf, 1e-3, 4, "tvl1", 10)
