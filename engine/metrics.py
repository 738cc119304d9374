"""Error figures against a ground truth, computed per frame and averaged over frames."""

from __future__ import annotations

import numpy as np

from api_schemas import Metrics


def psnr_per_frame(x: np.ndarray, truth: np.ndarray, peak: float) -> np.ndarray:
    x = x.reshape(-1, *x.shape[-2:]).astype(np.float64)
    truth = truth.reshape(-1, *truth.shape[-2:]).astype(np.float64)
    mse = np.mean((x - truth) ** 2, axis=(1, 2))
    with np.errstate(divide="ignore"):
        return np.where(mse > 0, 10 * np.log10(peak**2 / np.maximum(mse, 1e-300)), np.inf)


def ssim_per_frame(x: np.ndarray, truth: np.ndarray, data_range: float) -> np.ndarray:
    from skimage.metrics import structural_similarity

    x = x.reshape(-1, *x.shape[-2:]).astype(np.float64)
    truth = truth.reshape(-1, *truth.shape[-2:]).astype(np.float64)
    return np.array(
        [structural_similarity(t, f, data_range=data_range) for f, t in zip(x, truth, strict=True)]
    )


def compare(x: np.ndarray, truth: np.ndarray, channels_last: bool = False) -> Metrics:
    """PSNR per frame (the last two axes; a 1-D series is one 1 x N frame) and SSIM where the
    frames are at least 7 x 7 (scikit-image's window), else null. channels_last: a colour
    video (..., H, W, C), scored per frame and channel."""
    if channels_last:
        x, truth = np.moveaxis(x, -1, -3), np.moveaxis(truth, -1, -3)
    if truth.ndim < 2:
        x, truth = x.reshape(1, -1), truth.reshape(1, -1)
    peak = float(np.max(np.abs(truth)))
    peak = peak if peak > 0 else 1.0
    diff = np.linalg.norm((x - truth).ravel().astype(np.float64))
    ref = np.linalg.norm(truth.ravel().astype(np.float64))
    return Metrics(
        psnr=float(np.mean(psnr_per_frame(x, truth, peak))),
        ssim=float(np.mean(ssim_per_frame(x, truth, peak))) if min(truth.shape[-2:]) >= 7 else None,
        nrmse=float(diff / ref) if ref > 0 else float(diff),
        psnr_peak=peak,
    )
