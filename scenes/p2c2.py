"""The moving scene seen by a P2C2 camera: coded exposure, then s x s binning."""

from __future__ import annotations

import numpy as np

from scenes.coded_exposure import moving_scene
from scenes.textured import textured_moving_scene


def simulate_p2c2(
    snapshots: int = 1,
    frames_per_snapshot: int = 8,
    height: int = 64,
    width: int = 64,
    factor: int = 2,
    seed: int = 0,
    peak: float = 255.0,
    textured: bool = False,
) -> dict[str, np.ndarray]:
    """textured: the textured disc over a textured background (scenes.textured) instead of
    moving_scene's flat disc over a smooth background."""
    rng = np.random.default_rng(seed)
    scene = textured_moving_scene if textured else moving_scene
    video = scene(snapshots * frames_per_snapshot, height, width, rng) * peak
    mask = (rng.random((frames_per_snapshot, height, width)) < 0.5).astype(np.float64)
    coded = (video.reshape(snapshots, frames_per_snapshot, height, width) * mask[None]).sum(1)
    meas = coded.reshape(snapshots, height // factor, factor, width // factor, factor).sum((2, 4))
    return {
        "measurements": meas.astype(np.float32),
        "mask": mask.astype(np.float32),
        "ground_truth": video.astype(np.float32),
    }
