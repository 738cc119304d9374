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
