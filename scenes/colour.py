"""Colour scenes for Bayer coded exposure: moving crops of scikit-image's bundled colour
photographs (no download), and what a colour CACTI sensor records of them."""

from __future__ import annotations

from functools import cache

import numpy as np

from engine.colour import bilinear_demosaic, block_demosaic, colour_of_pixels

COLOUR_IMAGES = ("astronaut", "chelsea", "coffee", "rocket", "immunohistochemistry")


@cache
def _photo(name: str) -> np.ndarray:
    import skimage.data

    image = getattr(skimage.data, name)()[..., :3].astype(np.float64)
    return image / 255.0


def colour_video(
    seed: int, frames: int = 8, size: int = 64, speed: float = 1.0, direction_deg: float = 0.0
) -> np.ndarray:
    """(frames, size, size, 3) in [0, 1]: a crop of one photograph panning at `speed` px per
    sub-frame in `direction_deg`, sub-pixel by cubic interpolation."""
    from scipy.ndimage import shift

    rng = np.random.default_rng(seed)
    photo = _photo(COLOUR_IMAGES[rng.integers(len(COLOUR_IMAGES))])
    travel = int(np.ceil(speed * frames)) + 4
    span = size + 2 * travel
    y0 = rng.integers(0, photo.shape[0] - span + 1)
    x0 = rng.integers(0, photo.shape[1] - span + 1)
    canvas = photo[y0 : y0 + span, x0 : x0 + span]
    angle = np.deg2rad(direction_deg)
    vy, vx = speed * np.sin(angle), speed * np.cos(angle)
    out = np.empty((frames, size, size, 3))
    for t in range(frames):
        moved = shift(canvas, (vy * t, vx * t, 0), order=3, mode="nearest")
        out[t] = moved[travel : travel + size, travel : travel + size]
    return np.clip(out, 0.0, 1.0)


def colour_object_video(
    seed: int, frames: int = 8, size: int = 64
) -> tuple[np.ndarray, np.ndarray]:
    """(frames, size, size, 3) in [0, 1]: a still crop of one photograph (colour_video at speed
    0) crossed by a size/3 square cut from another, moving at 0.5, 1 or 2 px per sub-frame in a
    random direction (sub-pixel by bilinear interpolation); and that velocity (vy, vx)."""
    from scipy.ndimage import shift

    rng = np.random.default_rng([seed, 3])
    out = colour_video(seed, frames, size, speed=0.0)
    photo = _photo(COLOUR_IMAGES[rng.choice(len(COLOUR_IMAGES), 2, replace=False)[1]])
    side = size // 3
    top, left = rng.integers(0, photo.shape[0] - side), rng.integers(0, photo.shape[1] - side)
    patch = np.pad(photo[top : top + side, left : left + side], ((1, 1), (1, 1), (0, 0)), "edge")
    speed, angle = [1.0, 2.0, 0.5][seed % 3], rng.uniform(0, 2 * np.pi)
    velocity = speed * np.array([np.sin(angle), np.cos(angle)])
    first = np.full(2, size / 2 - side / 2) - velocity * frames / 2
    for t in range(frames):
        at = first + velocity * t
        row, col = int(np.floor(at[0])), int(np.floor(at[1]))
        moved = shift(patch, (at[0] - row, at[1] - col, 0), order=1, mode="nearest")
        rows, cols = min(side + 2, size - row), min(side + 2, size - col)
        out[t, row : row + rows, col : col + cols] = moved[:rows, :cols]
    return np.clip(out, 0.0, 1.0), velocity


def mosaic_capture(
    video: np.ndarray, pattern: str, seed: int, noise: float = 0.0, factor: int = 1
) -> dict[str, np.ndarray]:
    """One coded snapshot of a (T, H, W, 3) video through a random 0/1 shutter code and a Bayer
    filter `pattern` on a sensor `factor` times coarser (1: coded_exposure; > 1: p2c2, each
    sensor pixel summing a factor x factor block): the raw mosaic (1, H/f, W/f), the mask
    (T, H, W), the truth."""
    rng = np.random.default_rng([seed, 7])
    t, h, w, _ = video.shape
    mask = (rng.random((t, h, w)) < 0.5).astype(np.float32)
    colours = colour_of_pixels(pattern, h, w, factor)
    seen = np.take_along_axis(video, colours[None, :, :, None], axis=-1)[..., 0]  # (T, H, W)
    meas = (mask * seen).sum(0).reshape(h // factor, factor, w // factor, factor).sum((1, 3))
    if noise > 0:
        meas = meas + rng.normal(0, noise * np.sqrt(np.mean(meas**2)), meas.shape)
    return {
        "measurements": meas[None].astype(np.float32),
        "mask": mask,
        "ground_truth": video.astype(np.float32),
    }


def per_plane_baseline(capture: dict[str, np.ndarray], pattern: str) -> np.ndarray:
    """The published colour pipeline: each of the four Bayer planes as its own quarter-
    resolution CACTI (GAP-TV), the planes put back into a mosaic per sub-frame, then bilinear
    demosaicking. (T, H, W, 3)."""
    import engine
    from api_schemas import parse_spec

    meas, mask = capture["measurements"], capture["mask"]
    t, h, w = mask.shape
    spec = parse_spec({"model": {"system": "coded_exposure"}, "recon": {"prior": "tv"}})
    mosaic = np.zeros((t, h, w))
    for dy in (0, 1):
        for dx in (0, 1):
            plane = {
                "measurements": meas[:, dy::2, dx::2],
                "mask": mask[:, dy::2, dx::2],
            }
            mosaic[:, dy::2, dx::2] = engine.reconstruct(spec, plane).array
    return bilinear_demosaic(mosaic, pattern)


def per_plane_p2c2_baseline(
    capture: dict[str, np.ndarray], pattern: str, factor: int
) -> np.ndarray:
    """The same published pipeline for a colour p2c2: each of the four planes of the coarse
    sensor as its own mono p2c2 (our default pipeline) of the patches it sees, the patches put
    back per sub-frame, then block_demosaic. (T, H, W, 3)."""
    import engine
    from api_schemas import parse_spec

    meas, mask = capture["measurements"], capture["mask"]
    t, h, w = mask.shape
    spec = parse_spec({"model": {"system": "p2c2", "spatial_factor": factor}})
    mosaic = np.zeros((t, h, w))
    for dy in (0, 1):
        for dx in (0, 1):
            rows = np.arange(h).reshape(-1, factor)[dy::2].ravel()
            cols = np.arange(w).reshape(-1, factor)[dx::2].ravel()
            plane = {
                "measurements": meas[:, dy::2, dx::2],
                "mask": mask[:, rows][:, :, cols],
            }
            mosaic[np.ix_(range(t), rows, cols)] = engine.reconstruct(spec, plane).array
    return block_demosaic(mosaic, pattern, factor)
