"""The per-frame TV denoiser is scikit-image's Chambolle iteration, frame by frame."""

import numpy as np
import pytest
from skimage.restoration import denoise_tv_chambolle

from engine import runtime
from engine.priors import tv_denoise_per_frame

runtime.configure()


@pytest.mark.parametrize("n_iter", [1, 2, 5, 40])
@pytest.mark.parametrize("weight", [0.05, 0.3])
def test_matches_scikit_image_per_frame(n_iter: int, weight: float) -> None:
    rng = np.random.default_rng(0)
    frames = np.cumsum(rng.standard_normal((3, 20, 17)), axis=2) * 0.1 + rng.random((3, 20, 17))
    ours = np.asarray(tv_denoise_per_frame(frames.astype(np.float64), weight, n_iter))
    for f in range(3):
        theirs = denoise_tv_chambolle(frames[f], weight=weight, max_num_iter=n_iter)
        np.testing.assert_allclose(ours[f], theirs, rtol=0, atol=1e-10)


def test_weight_zero_is_identity_and_constant_frames_stay_constant() -> None:
    frames = np.full((2, 8, 8), 0.7)
    np.testing.assert_array_equal(np.asarray(tv_denoise_per_frame(frames, 0.0, 5)), frames)
    np.testing.assert_allclose(np.asarray(tv_denoise_per_frame(frames, 0.3, 5)), frames)


def test_float32_stays_float32() -> None:
    frames = np.random.default_rng(1).random((2, 8, 8)).astype(np.float32)
    assert tv_denoise_per_frame(frames, 0.3, 5).dtype == np.float32


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("n_iter", [1, 2, 5, 12])
def test_without_the_early_stop_it_is_scikit_image_at_eps_zero(n_iter: int, dtype) -> None:
    """GAP's capped denoiser: every frame runs all its steps, as scikit-image does with
    eps = 0 (which never stops early); a constant frame stays constant."""
    rng = np.random.default_rng(2)
    frames = np.cumsum(rng.standard_normal((3, 19, 23)), axis=1) * 0.1 + rng.random((3, 19, 23))
    ours = np.asarray(tv_denoise_per_frame(frames.astype(dtype), 0.2, n_iter, early_stop=False))
    assert ours.dtype == dtype
    for f in range(3):
        theirs = denoise_tv_chambolle(frames[f], weight=0.2, max_num_iter=n_iter, eps=0.0)
        np.testing.assert_allclose(
            ours[f], theirs, rtol=0, atol=1e-10 if dtype == np.float64 else 2e-5
        )
    flat = np.full((2, 8, 8), 0.7, dtype)
    np.testing.assert_allclose(
        np.asarray(tv_denoise_per_frame(flat, 0.3, 5, early_stop=False)), flat
    )
