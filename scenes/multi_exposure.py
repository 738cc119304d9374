"""A sharp textured image with edges, blurred by K box lengths along one direction (the
band-limited box of engine.deblur), with Gaussian noise. The scene extends past the frame
(blurred on a larger canvas, then cropped), as a camera sees it: nothing wraps around."""

from __future__ import annotations

import numpy as np


def sharp_scene(height: int, width: int, rng: np.random.Generator) -> np.ndarray:
    """(H, W) in [0, 1]: fine texture, a few flat rectangles and a disc (sharp edges)."""
    from scipy.ndimage import gaussian_filter

    texture = gaussian_filter(rng.random((height, width)), 1.0)
    image = 0.3 + 0.4 * (texture - texture.min()) / np.ptp(texture)
    yy, xx = np.mgrid[0:height, 0:width]
    for _ in range(4):
        r0, c0 = rng.integers(0, height - height // 4), rng.integers(0, width - width // 4)
        image[r0 : r0 + height // 5, c0 : c0 + width // 6] = rng.uniform(0.05, 0.95)
    disc = (yy - height * 0.6) ** 2 + (xx - width * 0.4) ** 2 <= (min(height, width) / 7) ** 2
    image[disc] = 0.9
    return image


def simulate_multi_exposure(
    blur_lengths_px=(5.0, 9.0, 14.0),
    direction_deg: float = 30.0,
    height: int = 64,
    width: int = 64,
    noise_rms: float = 0.01,
    seed: int = 0,
    peak: float = 255.0,
) -> dict[str, np.ndarray]:
    """measurements (K, H, W) and ground_truth (H, W) in units of peak.

    At constant velocity each frame's exposure is proportional to its blur length, so a short
    frame gathers less light: frames are brightness-normalised and the read noise, noise_rms of
    peak in the longest frame, grows as L_max / L_k in the others."""
    from scenes.zoo_captures import motion_blurred

    rng = np.random.default_rng(seed)
    # the scene goes on past the frame: blurred on a larger canvas, then cropped (no wrap)
    margin = int(max(blur_lengths_px)) + 8
    canvas = sharp_scene(height + 2 * margin, width + 2 * margin, rng)
    image = canvas[margin:-margin, margin:-margin]
    frames = motion_blurred(
        canvas, blur_lengths_px, direction_deg, np.zeros(len(blur_lengths_px)), margin
    )
    lengths = np.maximum(np.asarray(blur_lengths_px, float), 1.0)
    sigma = noise_rms * lengths.max() / lengths
    frames = frames + rng.normal(0.0, 1.0, frames.shape) * sigma[:, None, None]
    return {
        "measurements": (frames * peak).astype(np.float32),
        "ground_truth": (image * peak).astype(np.float32),
    }
