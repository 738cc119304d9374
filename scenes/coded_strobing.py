"""A periodic scene (a few harmonics of one fundamental, varying smoothly over the frame) seen
by a camera whose shutter opens or closes in every slot of each frame."""

from __future__ import annotations

import numpy as np


def periodic_scene(
    slots: int,
    height: int,
    width: int,
    slot_seconds: float,
    period_seconds: float,
    harmonics: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """(slots, H, W) in [0, 1]: per pixel a mean plus harmonics of amplitude ~ 1/h with
    smoothly varying amplitude and phase maps, sampled at slot centres."""
    from scipy.ndimage import gaussian_filter

    def smooth_map():
        field = gaussian_filter(rng.standard_normal((height, width)), max(height, width) / 6)
        return (field - field.mean()) / (field.std() + 1e-12)

    t = (np.arange(slots) + 0.5) * slot_seconds
    x = 0.5 + 0.05 * smooth_map()[None]
    for h in range(1, harmonics + 1):
        amplitude = (0.2 / h) * (1 + 0.3 * smooth_map())
        phase = rng.uniform(0, 2 * np.pi) + 1.5 * smooth_map()
        x = x + amplitude[None] * np.cos(2 * np.pi * h * t[:, None, None] / period_seconds + phase)
    return np.clip(x, 0.0, 1.0)


def simulate_coded_strobing(
    frames: int = 50,
    slots_per_frame: int = 80,
    slot_seconds: float = 1 / 2000,
    period_seconds: float = 1 / 97.3,
    harmonics: int = 4,
    height: int = 16,
    width: int = 16,
    code: str = "random",
    open_fraction: float = 0.5,
    noise_sigma: float | None = None,
    noise_rms: float = 0.01,
    seed: int = 0,
    peak: float = 255.0,
) -> dict[str, np.ndarray]:
    """measurements (M, H, W), code (N,), ground_truth (N, H, W) in units of peak.

    code "random": each slot open with probability open_fraction; "strobe": classical
    strobing, one open slot per frame (the first). Noise: Gaussian, noise_sigma in peak units
    when given, else noise_rms times the measurements' rms."""
    rng = np.random.default_rng(seed)
    slots = frames * slots_per_frame
    video = periodic_scene(slots, height, width, slot_seconds, period_seconds, harmonics, rng)
    video = video * peak
    if code == "random":
        shutter = (rng.random(slots) < open_fraction).astype(np.float64)
    elif code == "strobe":
        shutter = np.zeros(slots)
        shutter[::slots_per_frame] = 1.0
    else:
        raise ValueError(f"unknown code {code!r}: 'random' or 'strobe'")
    meas = (video * shutter[:, None, None]).reshape(frames, slots_per_frame, height, width).sum(1)
    sigma = noise_sigma if noise_sigma is not None else noise_rms * np.sqrt(np.mean(meas**2))
    meas = meas + rng.normal(0.0, sigma, meas.shape)
    return {
        "measurements": meas.astype(np.float32),
        "code": shutter.astype(np.float32),
        "ground_truth": video.astype(np.float32),
        "noise_sigma": np.float64(sigma),
    }
