"""A smooth textured background with a bright disc moving across it, seen by a coded shutter."""

from __future__ import annotations

import numpy as np


def moving_scene(frames: int, height: int, width: int, rng: np.random.Generator) -> np.ndarray:
    """(frames, H, W) in [0, 1]: low-frequency background plus a disc moving 1.5 px per frame."""
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float64)
    background = 0.35 + 0.15 * np.sin(2 * np.pi * xx / width * 2 + rng.uniform(0, 6)) * np.cos(
        2 * np.pi * yy / height * 1.5 + rng.uniform(0, 6)
    )
    background += 0.1 * (yy / height)
    radius = min(height, width) / 6
    video = np.empty((frames, height, width))
    for t in range(frames):
        cy = height / 2 + 0.15 * height * np.sin(t / max(frames, 1) * np.pi)
        cx = width / 4 + 1.5 * t
        disc = ((yy - cy) ** 2 + (xx - cx) ** 2) <= radius**2
        video[t] = np.where(disc, 0.9, background)
    return np.clip(video, 0.0, 1.0)


def simulate_coded_exposure(
    snapshots: int = 2,
    frames_per_snapshot: int = 8,
    height: int = 64,
    width: int = 64,
    seed: int = 0,
    noise_rms: float = 0.0,
    peak: float = 255.0,
) -> dict[str, np.ndarray]:
    """measurements (K,H,W), mask (T,H,W) binary 50%, ground_truth (K*T,H,W), in units of peak."""
    rng = np.random.default_rng(seed)
    video = moving_scene(snapshots * frames_per_snapshot, height, width, rng) * peak
    mask = (rng.random((frames_per_snapshot, height, width)) < 0.5).astype(np.float64)
    coded = video.reshape(snapshots, frames_per_snapshot, height, width) * mask[None]
    meas = coded.sum(axis=1)
    if noise_rms > 0:
        meas = meas + rng.normal(0.0, noise_rms * np.sqrt(np.mean(meas**2)), meas.shape)
    return {
        "measurements": meas.astype(np.float32),
        "mask": mask.astype(np.float32),
        "ground_truth": video.astype(np.float32),
    }
