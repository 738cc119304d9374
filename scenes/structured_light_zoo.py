"""A zoo of media for compressive structured light: what a lab puts in front of the projector.

Kinds (each drawn with any seed; densities peak at 1):
- `small_puffs`: 24 raised-cosine puffs of radius 3-8 % of each side (fine smoke);
- `large_puffs`: 8 puffs of radius 10-25 % (a thick cloud);
- `mixed_puffs`: 12 puffs of radius 3-30 %;
- `thin_sheets`: 3 tilted sheets about one voxel thick (a laser-sheet-like or layered medium);
- `sphere`: one ball of uniform density 1 with a one-voxel soft edge (a calibration target of
  known density);
- `drifting_plume`: mixed puffs that rise by `drift` voxels per time step (T > 1 only).
"""

from __future__ import annotations

import numpy as np

from scenes.structured_light import coded_images, coded_patterns, smoke_volume

STILL_KINDS = ("small_puffs", "large_puffs", "mixed_puffs", "thin_sheets", "sphere")
KINDS = (*STILL_KINDS, "drifting_plume")
PUFFS = {"small_puffs": (24, (0.03, 0.08)), "large_puffs": (8, (0.1, 0.25))}
MIXED = (12, (0.03, 0.3))


def _grid(depth: int, height: int, width: int) -> np.ndarray:
    return np.stack(
        np.meshgrid(np.arange(depth), np.arange(height), np.arange(width), indexing="ij"),
        axis=-1,
    ).astype(np.float64)


def thin_sheets(depth: int, height: int, width: int, rng, sheets: int = 3) -> np.ndarray:
    grid = _grid(depth, height, width)
    size = np.array([depth, height, width], float)
    volume = np.zeros((depth, height, width))
    for _ in range(sheets):
        normal = rng.normal(size=3)
        normal[0] += 2.0 * np.sign(normal[0] or 1.0)  # facing the camera, mostly
        normal /= np.linalg.norm(normal)
        centre = rng.uniform(0.25, 0.75, size=3) * size
        distance = (grid - centre) @ normal
        volume += rng.uniform(0.5, 1.0) * np.exp(-0.5 * (distance / 0.7) ** 2)
    return volume / volume.max()


def sphere(depth: int, height: int, width: int, rng) -> np.ndarray:
    grid = _grid(depth, height, width)
    size = np.array([depth, height, width], float)
    centre = rng.uniform(0.4, 0.6, size=3) * size
    radius = rng.uniform(0.2, 0.3) * size.min()
    distance = np.linalg.norm(grid - centre, axis=-1)
    return np.clip(radius + 0.5 - distance, 0.0, 1.0)


def medium(
    kind: str, depth: int, height: int, width: int, seed: int, frames: int = 1, drift: float = 1.0
) -> np.ndarray:
    """(T, D, H, W) density of one zoo member."""
    rng = np.random.default_rng([seed, KINDS.index(kind)])
    if kind == "drifting_plume":
        puffs, radius = MIXED
        return smoke_volume(depth, height, width, rng, frames, puffs, radius, drift)
    if kind in PUFFS or kind == "mixed_puffs":
        puffs, radius = PUFFS.get(kind, MIXED)
        still = smoke_volume(depth, height, width, rng, 1, puffs, radius)[0]
    elif kind == "thin_sheets":
        still = thin_sheets(depth, height, width, rng)
    elif kind == "sphere":
        still = sphere(depth, height, width, rng)
    else:
        raise ValueError(f"unknown medium {kind!r}; the zoo has {', '.join(KINDS)}")
    return np.repeat(still[None], frames, axis=0)


def capture(
    kind: str,
    depth: int,
    size: int,
    patterns: int,
    seed: int,
    frames: int = 1,
    noise: float = 0.0,
    drift: float = 0.5,
    codes: str = "stripes",
) -> dict[str, np.ndarray]:
    """A noise-free (or Gaussian-noise, relative to the largest image) capture of one member
    under its own random binary codes (their own seed stream), with its ground truth: `stripes`
    (m, D), the same on every camera row, or `rows` (m, D, H), each row its own."""
    volume = medium(kind, depth, size, size, seed, frames, drift)
    rng = np.random.default_rng([seed, 100 + KINDS.index(kind)])
    code = coded_patterns(codes, patterns, depth, size, rng)
    images = coded_images(code, volume)
    if noise > 0:
        images = images + noise * images.max() * rng.standard_normal(images.shape)
    if frames == 1:
        volume, images = volume[0], images[0]
    return {"measurements": images, "patterns": code, "ground_truth": volume}
