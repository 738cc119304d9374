"""Non-local low-rank denoising of video blocks (the patch prior of DeSCI, Liu et al. 2019).

Similar space-time patches are grouped by block matching; each group (K patches of p x p) is
a K x p^2 matrix of low rank up to noise, so its singular values are shrunk by the weighted
nuclear norm's closed form (WNNM, Gu et al. 2014): weights c sqrt(K) sigma^2 / (s_i + eps),
s_i the noise-free singular value estimated as sqrt(max(lambda_i - p^2 sigma^2, 0)); the
group's mean patch is kept out of the shrinkage. Denoised patches are put back and every pixel
averaged over the patches that cover it.

The singular vectors come from the K x K Gram matrix (K is smaller than p^2), so a group costs
one small symmetric eigendecomposition. Block matching finds, for reference patches on a grid
of stride `stride` in every frame, the K nearest patches (squared distance) within +-`radius`
pixels in frames up to `frames_apart` away; its distances are computed one offset at a time
over the whole block, so memory stays at a few images per offset.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class NonlocalConfig(NamedTuple):
    patch: int = 8
    stride: int = 6
    radius: int = 6
    frames_apart: int = 1
    group: int = 16
    shrink: float = 1.0  # WNNM's c
    # "one_step": weights from the noise-free singular values estimated once (CVPR'14);
    # "fixed_point": the weighted problem's closed-form fixed point (IJCV'17, as DeSCI).
    rule: str = "one_step"
    # the groups' singular vectors are recomputed every n-th pass over the same groups; the
    # passes between keep the last ones and re-estimate only the singular values (see
    # shrink_groups)
    eigen_every: int = 1


def patch_grid(n: int, patch: int, stride: int) -> np.ndarray:
    """Patch origins every `stride` pixels, the last flush with the edge (so all are covered)."""
    if n < patch:
        raise ValueError(f"a frame side of {n} is smaller than the {patch}-pixel patch")
    origins = list(range(0, n - patch + 1, stride))
    if origins[-1] != n - patch:
        origins.append(n - patch)
    return np.asarray(origins, np.int32)


def _offsets(config: NonlocalConfig, frames: int) -> np.ndarray:
    r, d = config.radius, min(config.frames_apart, frames - 1)
    return np.asarray(
        [
            (dt, dy, dx)
            for dt in range(-d, d + 1)
            for dy in range(-r, r + 1)
            for dx in range(-r, r + 1)
        ],
        np.int32,
    )


@functools.partial(jax.jit, static_argnames=("config",))
def block_match(video: jax.Array, config: NonlocalConfig) -> jax.Array:
    """Groups for one (T, H, W) block: (N, K, 3) integer (t, y, x) origins, the reference patch
    first (its distance is zero), N = T * rows * columns of the reference grid."""
    frames, height, width = video.shape
    p, r = config.patch, config.radius
    offsets = _offsets(config, frames)
    if config.group > len(offsets):
        raise ValueError(f"group of {config.group} is larger than the {len(offsets)} candidates")
    d = int(np.max(np.abs(offsets[:, 0])))
    gy, gx = patch_grid(height, p, config.stride), patch_grid(width, p, config.stride)
    padded = jnp.pad(video, ((d, d), (r, r), (r, r)))
    t0 = jnp.arange(frames)[:, None, None]

    def distances(offset):
        dt, dy, dx = offset[0], offset[1], offset[2]
        shifted = jax.lax.dynamic_slice(padded, (d + dt, r + dy, r + dx), video.shape)
        squared = (video - shifted) ** 2
        # box sums at the grid as p column (then row) slices added up: twice as fast on
        # XLA's CPU as one gather of every patch's pixels summed
        across = sum(squared[:, :, gx + i] for i in range(p))  # (T, H, columns)
        box = sum(across[:, gy + i, :] for i in range(p))  # (T, rows, columns)
        inside = (
            (t0 + dt >= 0)
            & (t0 + dt < frames)
            & (gy[None, :, None] + dy >= 0)
            & (gy[None, :, None] + dy <= height - p)
            & (gx[None, None, :] + dx >= 0)
            & (gx[None, None, :] + dx <= width - p)
        )
        # the reference itself ranks first even against exact copies (ties)
        itself = (dt == 0) & (dy == 0) & (dx == 0)
        return jnp.where(itself, -1.0, jnp.where(inside, box, jnp.inf))

    dist = jax.lax.map(distances, jnp.asarray(offsets), batch_size=8)
    _, nearest = jax.lax.top_k(-jnp.moveaxis(dist, 0, -1), config.group)  # (T, rows, cols, K)
    chosen = jnp.asarray(offsets)[nearest]
    origin = jnp.stack(
        jnp.broadcast_arrays(
            t0[..., None],
            jnp.asarray(gy)[None, :, None, None],
            jnp.asarray(gx)[None, None, :, None],
        ),
        -1,
    )
    return (origin + chosen).reshape(-1, config.group, 3)


def _pixel_index(groups: jax.Array, patch: int):
    span = jnp.arange(patch)
    t = groups[..., 0][..., None, None]
    y = groups[..., 1][..., None, None] + span[:, None]
    x = groups[..., 2][..., None, None] + span[None, :]
    return t, y, x


def _flat_index(groups: jax.Array, shape: tuple, patch: int) -> jax.Array:
    """Each grouped patch's pixels as offsets into the raveled (T, H, W) block, (N, K, p*p).
    XLA's CPU gather and scatter-add run about three times faster on one flat index than on
    three coordinate arrays, and the patches' gather and scatter are most of a denoising pass
    after the small eigendecompositions."""
    if np.prod(shape) >= 2**31:  # the index is int32 (JAX's default)
        raise ValueError(f"a block of {shape} voxels is too large to index with int32")
    t, y, x = _pixel_index(groups, patch)
    flat = (t * shape[1] + y) * shape[2] + x
    return flat.reshape(*groups.shape[:2], patch * patch)


def _scatter_add(video: jax.Array, index: jax.Array, values: jax.Array) -> jax.Array:
    total = jnp.zeros(video.size, video.dtype).at[index.ravel()].add(values.ravel())
    return total.reshape(video.shape)


@functools.partial(jax.jit, static_argnames=("patch",))
def coverage(video: jax.Array, groups: jax.Array, patch: int) -> jax.Array:
    """How many grouped patches cover each pixel (the aggregation's denominator)."""
    index = _flat_index(groups, video.shape, patch)
    return _scatter_add(video, index, jnp.ones(index.shape, video.dtype))


def _gain(s, sigma, k: int, p: int, config: NonlocalConfig, dtype):
    """Each singular value's factor: shrunk value over the value."""
    tiny, eps = jnp.finfo(dtype).tiny, jnp.finfo(dtype).eps
    if config.rule == "fixed_point":
        c0 = float(2.0 * config.shrink * np.sqrt(k)) * sigma**2
        delta = (s + eps) ** 2 - 4.0 * c0
        shrunk = jnp.where(delta > 0, (s - eps + jnp.sqrt(jnp.maximum(delta, 0.0))) / 2, 0.0)
    else:
        clean = jnp.sqrt(jnp.maximum(s**2 - p * p * sigma**2, 0.0))
        weights = float(config.shrink * np.sqrt(k)) * sigma**2 / (clean + eps)
        shrunk = s - weights
    return jnp.where(s > tiny, jnp.maximum(shrunk, 0.0) / jnp.maximum(s, tiny), 0.0)


def lowrank_denoise(
    video: jax.Array, groups: jax.Array, count: jax.Array, sigma: jax.Array, config: NonlocalConfig
) -> jax.Array:
    """One pass of group-wise weighted singular-value shrinkage over a (T, H, W) block."""
    return shrink_groups(video, groups, count, sigma, config)[0]


def shrink_groups(
    video: jax.Array,
    groups: jax.Array,
    count: jax.Array,
    sigma: jax.Array,
    config: NonlocalConfig,
    basis: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array]:
    """lowrank_denoise, and the groups' singular vectors it used, (N, n, n) with n the smaller
    Gram matrix's side. Given `basis` (those of an earlier pass over the same groups), no
    eigendecomposition is made: the singular values are the Rayleigh quotients of the current
    Gram matrices in those vectors. Between GAP iterations a group's patches change little, so
    its vectors do too, and the small eigendecompositions are half of a pass's time."""
    p = config.patch
    index = _flat_index(groups, video.shape, p)
    m = video.ravel()[index]  # (N, K, p * p)
    k = m.shape[1]
    mean = m.mean(axis=1, keepdims=True)
    m = m - mean
    # the singular vectors from the smaller of the two Gram matrices
    wide = k > p * p
    gram = jnp.swapaxes(m, 1, 2) @ m if wide else m @ jnp.swapaxes(m, 1, 2)
    if basis is None:
        eigenvalues, u = jnp.linalg.eigh(gram)
    else:
        u = basis
        eigenvalues = jnp.sum(u * (gram @ u), axis=1)
    s = jnp.sqrt(jnp.maximum(eigenvalues, 0.0))
    gain = _gain(s, sigma, k, p, config, video.dtype)
    projector = (u * gain[:, None, :]) @ jnp.swapaxes(u, 1, 2)
    shrunk = (m @ projector if wide else projector @ m) + mean
    total = _scatter_add(video, index, shrunk)
    return jnp.where(count > 0, total / jnp.maximum(count, 1.0), video), u


def basis_shape(groups: jax.Array, config: NonlocalConfig) -> tuple[int, ...]:
    """The shape of shrink_groups' singular vectors for groups (..., N, K, 3); empty when
    every pass decomposes (eigen_every 1), since none are kept."""
    side = min(config.group, config.patch**2) if config.eigen_every > 1 else 0
    return (*groups.shape[:-2], side, side)
