"""A textured moving scene: a textured disc crossing a static textured background.

Optical flow needs texture to lock onto; `moving_scene`'s smooth background and flat disc give
it almost none, so flow-based recovery is measured on this one as well.
"""

from __future__ import annotations

import numpy as np


def _texture(shape: tuple[int, int], rng: np.random.Generator, blur: float, low: float):
    from scipy.ndimage import gaussian_filter

    field = gaussian_filter(rng.random(shape), blur)
    return low + 0.6 * (field - field.min()) / np.ptp(field)


def textured_moving_scene(
    frames: int,
    height: int,
    width: int,
    rng: np.random.Generator,
    blur: float = 1.5,
    contrast: float = 0.0,
) -> np.ndarray:
    """(frames, H, W) in [0, 1]: the disc and its texture move (1.5, 0.5) px per frame
    (x, y) over a still background; `blur` (px) sets the texture's grain; `contrast` (0 to
    1) brightens the disc and darkens the background by that share of their texture's range,
    so the disc also stands out at low resolution."""
    from scipy.ndimage import shift

    pad = 20
    background = _texture((height + 2 * pad, width + 2 * pad), rng, blur, 0.2)
    pattern = _texture((height + 2 * pad, width + 2 * pad), rng, blur, 0.3)
    yy, xx = np.mgrid[0:height, 0:width]
    radius = min(height, width) / 6
    video = np.empty((frames, height, width))
    for t in range(frames):
        cy, cx = height / 2 + 0.5 * t, width / 4 + 1.5 * t
        disc = (yy - cy) ** 2 + (xx - cx) ** 2 <= radius**2
        moved = shift(pattern, (0.5 * t, 1.5 * t), order=3, mode="nearest")
        inner = (slice(pad, pad + height), slice(pad, pad + width))
        lift = 0.3 * contrast
        video[t] = np.where(disc, moved[inner] + lift, background[inner] - lift)
    return np.clip(video, 0.0, 1.0)
