"""A static textured background with a fast bright disc, seen by a flexible-voxel sensor."""

from __future__ import annotations

import numpy as np

from engine.operators.flexible_voxels import multiresolution_order


def simulate_flexible_voxels(
    frames: int = 2,
    block: int = 4,
    height: int = 64,
    width: int = 64,
    speed_px: float = 1.0,
    seed: int = 0,
    peak: float = 255.0,
) -> dict[str, np.ndarray]:
    """measurements (F,H,W) and ground_truth (F*K,H,W); the disc moves speed_px per sub-interval."""
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(seed)
    k = block * block
    order = multiresolution_order(block)
    background = gaussian_filter(rng.random((height, width)), 1.5)
    background = 0.2 + 0.6 * (background - background.min()) / np.ptp(background)
    yy, xx = np.mgrid[0:height, 0:width]
    video = np.empty((frames * k, height, width))
    radius = height / 8
    for t in range(frames * k):
        cx = width * 0.2 + speed_px * t
        disc = (yy - height / 2) ** 2 + (xx - cx) ** 2 <= radius**2
        video[t] = np.where(disc, 0.95, background)
    video *= peak
    tiled = np.tile(order, (height // block, width // block))
    sub = video.reshape(frames, k, height, width)
    meas = np.take_along_axis(sub, tiled[None, None], axis=1)[:, 0]
    return {"measurements": meas.astype(np.float32), "ground_truth": video.astype(np.float32)}
