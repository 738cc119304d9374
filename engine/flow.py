"""Dense optical flow in JAX: pyramidal Horn-Schunck with warping.

One implementation for every system that needs motion (flexible voxels' motion-aware merge,
P2C2's brightness constancy, single-pixel video). `flow(i0, i1)` returns (u, v), the
displacement in pixels along columns and rows that carries i0 onto i1: i1(r + v, c + u) ~ i0(r, c).
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
from jax.scipy.ndimage import map_coordinates

_AVERAGE = jnp.array([[1 / 12, 1 / 6, 1 / 12], [1 / 6, 0.0, 1 / 6], [1 / 12, 1 / 6, 1 / 12]])


def _conv_same(image: jax.Array, kernel: jax.Array) -> jax.Array:
    padded = jnp.pad(image, 1, mode="edge")
    out = jnp.zeros_like(image)
    h, w = image.shape
    for dr in range(3):
        for dc in range(3):
            out = out + kernel[dr, dc] * padded[dr : dr + h, dc : dc + w]
    return out


def _gradients(image: jax.Array) -> tuple[jax.Array, jax.Array]:
    padded = jnp.pad(image, 1, mode="edge")
    gx = (padded[1:-1, 2:] - padded[1:-1, :-2]) / 2.0
    gy = (padded[2:, 1:-1] - padded[:-2, 1:-1]) / 2.0
    return gx, gy


def warp(image: jax.Array, u: jax.Array, v: jax.Array) -> jax.Array:
    """image sampled at (r + v, c + u), bilinear, edges clamped."""
    rows, cols = jnp.meshgrid(jnp.arange(image.shape[0]), jnp.arange(image.shape[1]), indexing="ij")
    coords = [rows + v, cols + u]
    return map_coordinates(image, coords, order=1, mode="nearest")


def _horn_schunck_level(i0, i1, u, v, alpha, iterations):
    warped = warp(i1, u, v)
    gx, gy = _gradients((i0 + warped) / 2.0)
    gt = warped - i0
    denom = alpha**2 + gx * gx + gy * gy

    def body(_, duv):
        # Smoothness acts on the whole flow u + du, the data term on the increment du.
        du, dv = duv
        du_bar = _conv_same(u + du, _AVERAGE) - u
        dv_bar = _conv_same(v + dv, _AVERAGE) - v
        t = (gx * du_bar + gy * dv_bar + gt) / denom
        return du_bar - gx * t, dv_bar - gy * t

    zero = jnp.zeros_like(i0)
    du, dv = jax.lax.fori_loop(0, iterations, body, (zero, zero))
    return u + du, v + dv


def _downsample(image: jax.Array) -> jax.Array:
    h, w = (image.shape[0] // 2) * 2, (image.shape[1] // 2) * 2
    b = image[:h, :w]
    return (b[0::2, 0::2] + b[0::2, 1::2] + b[1::2, 0::2] + b[1::2, 1::2]) / 4.0


@partial(jax.jit, static_argnames=("levels", "iterations", "warps"))
def flow(
    i0: jax.Array,
    i1: jax.Array,
    alpha: float = 0.05,
    levels: int = 4,
    iterations: int = 100,
    warps: int = 3,
) -> tuple[jax.Array, jax.Array]:
    """Flow from i0 to i1 (same shape). alpha is the smoothness weight relative to an image
    scaled to [0, 1]; the images are scaled by their joint range first, so it is unitless."""
    lo = jnp.minimum(i0.min(), i1.min())
    span = jnp.maximum(jnp.maximum(i0.max(), i1.max()) - lo, jnp.finfo(i0.dtype).tiny)
    pyramid = [((i0 - lo) / span, (i1 - lo) / span)]
    for _ in range(levels - 1):
        a, b = pyramid[-1]
        if min(a.shape) < 32:  # keep the coarsest level at 16 px or more
            break
        pyramid.append((_downsample(a), _downsample(b)))
    u = jnp.zeros_like(pyramid[-1][0])
    v = jnp.zeros_like(pyramid[-1][0])
    for level, (a, b) in enumerate(reversed(pyramid)):
        if level > 0:
            u = 2.0 * jax.image.resize(u, a.shape, "linear")
            v = 2.0 * jax.image.resize(v, a.shape, "linear")
        # a loop, not unrolled: the same step per warp, compiled once (a 3-level, 3-warp
        # flow of 7 frame pairs at 64 x 64: compile 2.7 -> 1.7 s)
        u, v = jax.lax.fori_loop(
            0,
            warps,
            lambda _, uv, a=a, b=b: _horn_schunck_level(a, b, *uv, alpha, iterations),
            (u, v),
        )
    return u, v


CONSISTENCY_PX = 0.5  # forward + backward flow must cancel to within this to be trusted


def consistent_flow(frames: jnp.ndarray, alpha: float = 0.05):
    """(u, v, ok_fw, ub, vb, ok_bw) between consecutive frames, with the consistency masks;
    alpha is `flow`'s smoothness weight."""
    u, v = jax.vmap(lambda a, b: flow(a, b, alpha))(frames[:-1], frames[1:])
    ub, vb = jax.vmap(lambda a, b: flow(a, b, alpha))(frames[1:], frames[:-1])
    fw_miss = jnp.hypot(u + jax.vmap(warp)(ub, u, v), v + jax.vmap(warp)(vb, u, v))
    bw_miss = jnp.hypot(ub + jax.vmap(warp)(u, ub, vb), vb + jax.vmap(warp)(v, ub, vb))
    ok_fw = (fw_miss < CONSISTENCY_PX).astype(frames.dtype)
    ok_bw = (bw_miss < CONSISTENCY_PX).astype(frames.dtype)
    return u, v, ok_fw, ub, vb, ok_bw
