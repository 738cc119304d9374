"""Smoke-like media seen by compressive structured light: smooth puffs of density with empty
space between them, random binary stripe patterns, optional attenuation and noise."""

from __future__ import annotations

import numpy as np


def smoke_ray(depth: int, rng, puffs: int = 2) -> np.ndarray:
    """(D,) density along one ray: `puffs` raised-cosine puffs (smooth, compact support) of
    half-width D/64 .. D/32, with empty space between them; peak 1."""
    z = np.arange(depth, dtype=np.float64)
    rho = np.zeros(depth)
    for _ in range(puffs):
        centre = rng.uniform(0.15, 0.85) * depth
        half_width = rng.uniform(0.5, 1.0) * depth / 32
        height = rng.uniform(0.4, 1.0)
        inside = np.abs(z - centre) < half_width
        rho[inside] += height * 0.5 * (1 + np.cos(np.pi * (z[inside] - centre) / half_width))
    return rho / rho.max()


def smoke_volume(
    depth: int,
    height: int,
    width: int,
    rng,
    frames: int = 1,
    puffs: int = 24,
    radius: tuple[float, float] = (0.03, 0.08),
    drift: float = 1.0,
) -> np.ndarray:
    """(T, D, H, W) density: raised-cosine 3-D puffs (radii the given fractions of each side)
    that drift `drift` voxels per time step (a rising plume when frames > 1), peak 1."""
    grid = np.stack(
        np.meshgrid(np.arange(depth), np.arange(height), np.arange(width), indexing="ij"),
        axis=-1,
    ).astype(np.float64)
    size = np.array([depth, height, width], float)
    centres = rng.uniform(0.25, 0.75, size=(puffs, 3)) * size
    radii = rng.uniform(*radius, size=(puffs, 1)) * size
    heights = rng.uniform(0.4, 1.0, size=puffs)
    velocity = np.array([0.0, -drift, 0.3 * drift])  # up the image, a little sideways
    volume = np.zeros((frames, depth, height, width))
    for t in range(frames):
        for c, r, h in zip(centres + t * velocity, radii, heights, strict=True):
            dist = np.sqrt(np.sum(((grid - c) / r) ** 2, axis=-1))
            inside = dist < 1
            volume[t][inside] += h * 0.5 * (1 + np.cos(np.pi * dist[inside]))
    return volume / max(volume.max(), 1e-12)


def stripe_patterns(m: int, depth: int, rng, probability: float = 0.5) -> np.ndarray:
    """(m, D) random binary patterns: each stripe (slice) lit with the given probability."""
    return (rng.uniform(size=(m, depth)) < probability).astype(np.float64)


def coded_patterns(codes: str, m: int, depth: int, rows: int, rng) -> np.ndarray:
    """Random binary codes: `stripes` (m, D), the same on every camera row, or `rows`
    (m, D, H), each of the `rows` camera rows its own (drawn row after row from rng)."""
    if codes == "stripes":
        return stripe_patterns(m, depth, rng)
    if codes == "rows":
        return np.stack([stripe_patterns(m, depth, rng) for _ in range(rows)], axis=-1)
    raise ValueError(f"unknown codes {codes!r}; stripes or rows")


def coded_images(code: np.ndarray, volume: np.ndarray) -> np.ndarray:
    """Noise-free, unattenuated images (..., m, H, W) of a (..., D, H, W) volume under
    coded_patterns' codes."""
    rule = "kdh,...dhw->...khw" if code.ndim == 3 else "kd,...dhw->...khw"
    return np.einsum(rule, code, volume)


def simulate_structured_light(
    depth: int = 32,
    height: int = 16,
    width: int = 16,
    patterns: int = 8,
    frames: int = 1,
    sigma_t: float = 0.0,
    noise: float = 0.0,
    seed: int = 0,
    projector_from: str = "left",
    drift: float = 1.0,
    codes: str = "stripes",
) -> dict[str, np.ndarray]:
    """Inputs for a structured_light job with ground truth: (m, H, W) measurements for one
    time step, (T, m, H, W) for several; noise is Gaussian, relative to the largest image."""
    import jax.numpy as jnp

    from engine import runtime
    from engine.operators.structured_light import render

    runtime.configure()
    rng = np.random.default_rng(seed)
    volume = smoke_volume(depth, height, width, rng, frames=frames, drift=drift)
    code = coded_patterns(codes, patterns, depth, height, rng)
    images = np.asarray(
        render(jnp.asarray(volume), jnp.asarray(code), sigma_t, projector_from), np.float64
    )
    if noise > 0:
        images = images + noise * images.max() * rng.standard_normal(images.shape)
    if frames == 1:
        volume, images = volume[0], images[0]
    return {"measurements": images, "patterns": code, "ground_truth": volume}


def simulate_smoke_rays(
    depth: int = 128, patterns: int = 32, rays: int = 16, seed: int = 0
) -> dict[str, np.ndarray]:
    """The 1-D case as a job: `rays` independent smoke rays (smoke_ray each) seen through the
    same random binary patterns, laid out as a (D, 1, rays) volume, noise-free."""
    rng = np.random.default_rng(seed)
    truth = np.stack([smoke_ray(depth, rng) for _ in range(rays)], axis=1)[:, None, :]
    codes = stripe_patterns(patterns, depth, rng)
    return {
        "measurements": np.einsum("kd,dhw->khw", codes, truth),
        "patterns": codes,
        "ground_truth": truth,
    }
