"""The structured-light volume as one problem (cs_3d): per-ray data, 3-D (or 4-D) TV coupling.

    min  w_value sum(x) + w_along ||D_d x||_1 + w_across (||D_h x||_1 + ||D_w x||_1)
         + w_time ||D_t x||_1,        x >= 0,
    s.t. A_a x = b on every ray       (or + 1/(2 weight) ||A_a x - b||^2, the penalised form)

x is (T, R, D) as in engine.solvers.per_ray: T time steps, R = H W camera rays on an H x W grid
(row-major), D depth samples per ray.

ADMM with the splits of per_ray.cs_admm (z1 = x: nonnegativity and the value term; z2 = D_d x:
differences along each ray) and one more, z3 = K x, where K stacks the differences that couple
rays: across the two image directions and, for a medium over time, in time. The coupling split
is linearised (a proximal term tau ||x - x_k||^2 with tau >= ||K||^2), so the x-step stays the
per-ray one, one matmul over all rays with M = (1 + tau) I + D_d^T D_d, and everything that
couples rays is a difference and a soft threshold. (The exact x-step, diagonal in a 3-D DCT,
converged in no fewer iterations and cost ten times as much per iteration here: JAX's CPU DCT
of a 128^3 volume takes 0.16 s against 0.01 s for the per-ray matmul.)

One penalty rho for the whole volume (the coupling split ties rays together), balanced by the
primal and dual residuals early on (Boyd et al. 2011, 3.4.1).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from engine.operators.differences import FiniteDifference
from engine.priors.base import soft_threshold
from engine.solvers import per_ray
from engine.solvers.common import penalty_factor, reference_norm
from engine.solvers.driver import ProgressCallback, Trace, run_iterations, stable_kernel


@dataclass(frozen=True)
class VolumeWeights:
    value: float
    along: float  # differences along each ray (depth)
    across: float  # differences between neighbouring rays (both image directions)
    time: float = 0.0
    data: float | None = None  # None: the data are a constraint; a number: the penalised form


def coupling_axes(shape: tuple[int, int, int, int], weights: VolumeWeights) -> tuple:
    """The (axis of (T, H, W, D), weight) pairs of the differences that couple rays; an axis of
    length 1 or a zero weight has none."""
    pairs = [(1, weights.across), (2, weights.across), (0, weights.time)]
    return tuple((axis, w) for axis, w in pairs if w > 0 and shape[axis] > 1)


class VolumeState(NamedTuple):
    x: jax.Array  # (T, R, D)
    z1: jax.Array
    u1: jax.Array
    z2: jax.Array
    u2: jax.Array
    z3: tuple  # one (T, H, W, D)-shaped difference per coupling axis
    u3: tuple
    rho: jax.Array  # scalar
    k: jax.Array


def _sum_sq(parts) -> jax.Array:
    return sum(jnp.sum(p * p) for p in parts)


def _coupling(rays_shape, grid, axes, dtype) -> FiniteDifference:
    """K: the differences that couple rays, on the (T, H, W, D) grid of a (T, R, D) volume."""
    frames, _, depth = rays_shape
    return FiniteDifference((frames, *grid, depth), dtype=dtype, axes=axes, boundary="valid")


@cache
def _volume_step(grid: tuple[int, int], axes: tuple[int, ...], penalised: bool):
    """One step function per configuration, so its compiled loop is reused across calls."""
    h, w = grid

    def as_grid(v):
        return v.reshape(v.shape[0], h, w, v.shape[-1])

    def as_rays(v):
        return v.reshape(v.shape[0], h * w, v.shape[-1])

    def couple(v):
        return _coupling(v.shape, grid, axes, v.dtype).parts(as_grid(v))

    def couple_adjoint(parts):
        if not parts:  # no coupling: the per-ray problem
            return 0.0
        shape = (parts[0].shape[0], h * w, parts[0].shape[-1])
        return as_rays(_coupling(shape, grid, axes, parts[0].dtype).parts_adjoint(parts))

    @stable_kernel
    def step(state: VolumeState, data):
        b, xs, w1, w2, w3, tau, b_norm = data
        rho = state.rho
        r = (state.z1 - state.u1) + per_ray.diff_depth_adjoint(state.z2 - state.u2)
        kx = couple(state.x)
        g = tuple(k - (z - u) for k, z, u in zip(kx, state.z3, state.u3, strict=True))
        r = r + tau * state.x - couple_adjoint(g)
        x = per_ray.x_step_apply(xs, r, b, rho if penalised else 0.0)
        dx = per_ray.diff_depth(x)
        z1 = jnp.maximum(x + state.u1 - w1 / rho, 0.0)
        z2 = soft_threshold(dx + state.u2, w2 / rho)
        kx = couple(x)
        z3 = tuple(
            soft_threshold(k + u, wk / rho) for k, u, wk in zip(kx, state.u3, w3, strict=True)
        )
        u1, u2 = state.u1 + x - z1, state.u2 + dx - z2
        u3 = tuple(u + k - z for u, k, z in zip(state.u3, kx, z3, strict=True))

        def balance_factor():
            primal = _sum_sq([x - z1, dx - z2]) + _sum_sq(
                [k - z for k, z in zip(kx, z3, strict=True)]
            )
            dual_vec = (
                (z1 - state.z1)
                + per_ray.diff_depth_adjoint(z2 - state.z2)
                + couple_adjoint(tuple(z - zo for z, zo in zip(z3, state.z3, strict=True)))
            )
            dual = rho**2 * jnp.sum(dual_vec * dual_vec)
            return penalty_factor(primal, dual, rho.dtype)

        balance = per_ray.balancing_step(state.k)
        factor = jax.lax.cond(balance, balance_factor, lambda: jnp.ones_like(rho))
        u1, u2 = u1 / factor, u2 / factor
        u3 = tuple(u / factor for u in u3)
        residual = jnp.linalg.norm(per_ray.forward(xs, z1) - b) / b_norm
        new = VolumeState(x, z1, u1, z2, u2, z3, u3, rho * factor, state.k + 1)
        return new, residual, jnp.asarray(jnp.nan, b.dtype)

    return step


def _x_of(state: VolumeState) -> jax.Array:
    return state.z1


def volume_admm(
    patterns: np.ndarray,
    attenuation: np.ndarray | None,
    b: jax.Array,
    grid: tuple[int, int],
    weights: VolumeWeights,
    max_iter: int,
    tol: float | None,
    x0: jax.Array | None = None,
    time_budget_s: float | None = None,
    progress: ProgressCallback | None = None,
) -> tuple[jax.Array, Trace]:
    """b (T, R, m) on an H x W grid of rays (R = H W, row-major) -> x (T, R, D) >= 0 and the
    trace; attenuation (T, R, D) or None, as for per_ray."""
    dtype = b.dtype
    frames, rays, _ = b.shape
    h, w = grid
    depth = np.shape(patterns)[1]
    if h * w != rays:
        raise ValueError(f"a {h} x {w} grid of rays has {h * w} rays, not {rays}")
    shape = (frames, h, w, depth)
    pairs = coupling_axes(shape, weights)
    axes = tuple(a for a, _ in pairs)
    coupling = FiniteDifference(shape, dtype=dtype, axes=axes, boundary="valid")
    tau = coupling.exact_norm_sq()
    metric = (1.0 + tau) * np.eye(depth) + per_ray.depth_gram(depth)
    fuse = attenuation is None and weights.data is None
    xs = per_ray.make_x_step(patterns, metric, attenuation, dtype, fused_b=b if fuse else None)
    penalised = weights.data is not None
    scale = 1.0 if weights.data is None else float(weights.data)
    b_norm = reference_norm(b)
    x_init = jnp.zeros((frames, rays, depth), dtype) if x0 is None else jnp.asarray(x0, dtype)
    grid_init = x_init.reshape(shape)
    z3 = coupling.parts(grid_init)
    top = max(weights.value, weights.along, weights.across, weights.time) * scale
    state = VolumeState(
        x=x_init,
        z1=jnp.maximum(x_init, 0.0),
        u1=jnp.zeros_like(x_init),
        z2=per_ray.diff_depth(x_init),
        u2=jnp.zeros((frames, rays, depth - 1), dtype),
        z3=z3,
        u3=tuple(jnp.zeros_like(z) for z in z3),
        rho=_initial_penalty(xs, b, top),
        k=jnp.asarray(0, jnp.int32),
    )
    data = (
        b,
        xs,
        jnp.asarray(weights.value * scale, dtype),
        jnp.asarray(weights.along * scale, dtype),
        tuple(jnp.asarray(wk * scale, dtype) for _, wk in pairs),
        jnp.asarray(tau, dtype),
        b_norm,
    )
    final, trace = run_iterations(
        "volume_admm",
        _volume_step((h, w), axes, penalised),
        _x_of,
        state,
        data,
        max_iter=max_iter,
        tol=tol,
        time_budget_s=time_budget_s,
        progress=progress,
        reuse=True,
    )
    trace.notes["penalty"] = float(final.rho)
    trace.notes["coupling_norm_sq"] = tau
    return final.z1, trace


def _initial_penalty(xs, b, weight: float):
    """One penalty for the volume: per_ray's rule (first thresholds a tenth of the RMS of the
    minimum-norm solution) over all rays together."""
    x = per_ray.x_step_apply(
        xs._replace(k=None, c=None), jnp.zeros((*b.shape[:-1], xs.a.shape[1]), b.dtype), b, 0.0
    )
    rms = jnp.sqrt(jnp.mean(x * x))
    level = jnp.maximum(rms, jnp.finfo(b.dtype).tiny)
    rho = max(weight, 1e-12) / (0.1 * level)
    return rho.astype(b.dtype)
