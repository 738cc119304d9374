"""The published GAP-TV recipe in numpy / scikit-image, as the baseline measured beside ours on
the same machine: accelerated GAP, 40 iterations, scikit-image's per-frame Chambolle TV with
weight 0.3 and 5 inner steps, on measurements / 255. Inputs and output in (T, H, W)."""

from __future__ import annotations

import numpy as np


def gap_tv_numpy(meas: np.ndarray, mask: np.ndarray, iterations: int = 40) -> np.ndarray:
    from skimage.restoration import denoise_tv_chambolle

    y = meas.astype(np.float64)
    phi = mask.astype(np.float64)
    phi_sum = phi.sum(0)
    phi_sum[phi_sum == 0] = 1
    x = y[None] * phi
    y1 = np.zeros_like(y)
    for _ in range(iterations):
        yb = (x * phi).sum(0)
        y1 = y1 + (y - yb)
        x = x + ((y1 - yb) / phi_sum)[None] * phi
        x = np.stack([denoise_tv_chambolle(f, weight=0.3, max_num_iter=5) for f in x])
    return x
