"""Isotropic 2-D total-variation denoising of each frame by Chambolle's projection algorithm,
capped as published GAP-TV caps it: a denoiser for plug-and-play GAP, not a converged prox
(that is engine.priors.total_variation.TotalVariation, for the proximal solvers).

This is the same iteration as scikit-image's `denoise_tv_chambolle` (the published GAP-TV recipe
uses it): forward differences with a zero last row/column, step 1/4, and its energy-based early
stop, evaluated per frame. It returns the iterate from the start of the last iteration, as
scikit-image does, so a capped number of inner steps gives the same smoothing.

The few inner steps are unrolled over the whole (T, H, W) stack, with a per-frame "still
running" mask standing in for scikit-image's per-frame `break`, so XLA fuses them. GAP runs
them without the stop (early_stop=False: scikit-image's iteration at eps = 0), which its
capped 5 steps hardly ever reach and whose per-frame sums cost a sixth of GAP-TV's time.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from engine.operators.differences import difference, difference_adjoint

_TAU = 0.25  # 1 / (2 * ndim) for 2-D: the largest step for which the projection converges


def _gradient(u: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Forward differences along rows and columns, zero in the last row / column."""
    return difference(u, -2, "zero"), difference(u, -1, "zero")


def _negative_divergence(p0: jax.Array, p1: jax.Array) -> jax.Array:
    """The adjoint of `_gradient`, applied to the dual field (p0, p1)."""
    return difference_adjoint(p0, -2, "zero") + difference_adjoint(p1, -1, "zero")


def tv_denoise_per_frame(
    frames: jax.Array,
    weight: float | jax.Array,
    n_iter: int,
    eps: float = 2.0e-4,
    early_stop: bool = True,
) -> jax.Array:
    """Denoise each frame of a (..., H, W) stack independently.

    A weight of 0 (as a number) returns the input; a traced weight must be positive. With
    early_stop False, every frame runs all n_iter steps (scikit-image's with eps = 0), which
    skips the per-frame energy sums: GAP's capped denoiser (see _all_steps).
    """
    if n_iter < 1 or (isinstance(weight, int | float) and weight == 0):
        return frames
    if not early_stop:
        return _all_steps(frames, jnp.asarray(weight, frames.dtype), n_iter)
    w = jnp.asarray(weight, frames.dtype)
    size = frames.shape[-1] * frames.shape[-2]
    per_frame = (-2, -1)

    p0 = jnp.zeros_like(frames)
    p1 = jnp.zeros_like(frames)
    result = frames
    running = jnp.ones((*frames.shape[:-2], 1, 1), dtype=bool)
    e_init = e_prev = None
    for i in range(n_iter):
        d = _negative_divergence(p0, p1) if i > 0 else None
        out = frames + d if d is not None else frames
        result = jnp.where(running, out, result)
        if i == n_iter - 1:
            break  # what follows only shapes the next iterate, which is never returned
        g0, g1 = _gradient(out)
        norm = jnp.sqrt(g0 * g0 + g1 * g1)
        energy = w * jnp.sum(norm, axis=per_frame, keepdims=True)
        if d is not None:
            energy = energy + jnp.sum(d * d, axis=per_frame, keepdims=True)
        energy = energy / size
        scale = 1.0 / (1.0 + norm * (_TAU / w))
        p0 = (p0 - _TAU * g0) * scale
        p1 = (p1 - _TAU * g1) * scale
        if i == 0:
            e_init = energy
        else:
            running = running & ~(jnp.abs(e_prev - energy) < eps * e_init)
        e_prev = energy
    return result


def _all_steps(frames: jax.Array, w: jax.Array, n_iter: int) -> jax.Array:
    """n_iter Chambolle steps without the energy stop, the differences as masked rolls (the
    dual field's last row and column stay zero, so the roll's wrap adds nothing): XLA fuses
    this into fewer passes, GAP-TV on the SCI scenes 16 % faster end to end (0.079 -> 0.068 s a
    256 x 256 x 8 snapshot on 2 cores). Within GAP-TV's 5 inner steps the stop moved the
    results by at most 0.13 of 255 (Drop; Runner and Traffic by round-off), the PSNR by under
    0.001 dB."""
    h, w_ = frames.shape[-2:]
    below = (jnp.arange(h) < h - 1)[:, None]
    right = (jnp.arange(w_) < w_ - 1)[None, :]
    p0 = jnp.zeros_like(frames)
    p1 = jnp.zeros_like(frames)
    out = frames
    for i in range(n_iter):
        if i > 0:
            out = frames + (jnp.roll(p0, 1, -2) - p0) + (jnp.roll(p1, 1, -1) - p1)
        if i == n_iter - 1:
            break  # what follows only shapes the next iterate, which is never returned
        g0 = jnp.where(below, jnp.roll(out, -1, -2) - out, 0.0)
        g1 = jnp.where(right, jnp.roll(out, -1, -1) - out, 0.0)
        scale = 1.0 / (1.0 + jnp.sqrt(g0 * g0 + g1 * g1) * (_TAU / w))
        p0 = (p0 - _TAU * g0) * scale
        p1 = (p1 - _TAU * g1) * scale
    return out
