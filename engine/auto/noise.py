"""Noise level from the data: the median absolute deviation of the finest wavelet band.

Donoho & Johnstone's estimator: sigma = median(|d|) / 0.6745 over the finest Haar detail
coefficients (the diagonal HH band of each image for 2-D data), which a smooth or
piecewise-smooth signal leaves almost empty. It suits image-like measurements (coded frames);
it says nothing about the noise on random projections, whose values are not smooth.
"""

from __future__ import annotations

import numpy as np

MAD_TO_SIGMA = 0.6745  # median |N(0, 1)|


def estimate_noise_mad(y: np.ndarray) -> float:
    y = np.asarray(y, dtype=np.float64)
    if y.ndim >= 2 and min(y.shape[-2:]) >= 2:
        h, w = (y.shape[-2] // 2) * 2, (y.shape[-1] // 2) * 2
        b = y[..., :h, :w]
        detail = (
            b[..., 0::2, 0::2] - b[..., 0::2, 1::2] - b[..., 1::2, 0::2] + b[..., 1::2, 1::2]
        ) / 2.0
    else:
        v = y.reshape(-1)
        n = (v.size // 2) * 2
        detail = (v[0:n:2] - v[1:n:2]) / np.sqrt(2.0)
    if detail.size == 0:
        return 0.0
    return float(np.median(np.abs(detail)) / MAD_TO_SIGMA)
