"""Isotropic 2-D total-variation denoising of each frame by Chambolle's projection algorithm,
capped as published GAP-TV caps it: a denoiser for plug-and-play GAP, not a converged prox
(that is engine.priors.total_variation.TotalVariation, for the proximal solvers).

This is the same iteration as scikit-image's `denoise_tv_chambolle` (the published GAP-TV recipe
uses it): forward differences with a zero last row/column, step 1/4, and its energy-based early
stop, evaluated per frame. It returns the iterate from the start of the last iteration, as
scikit-image does, so a capped number of inner steps gives the same smoothing.

The few inner steps are unrolled over the whole (T, H, W) stack, with a per-frame "still
running" mask standing in for scikit-image's per-frame `break`, so XLA fuses them.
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
    frames: jax.Array, weight: float | jax.Array, n_iter: int, eps: float = 2.0e-4
) -> jax.Array:
    """Denoise each frame of a (..., H, W) stack independently.

    A weight of 0 (as a number) returns the input; a traced weight must be positive.
    """
    if n_iter < 1 or (isinstance(weight, int | float) and weight == 0):
        return frames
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
