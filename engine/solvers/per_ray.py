"""Many small problems that share one m x D matrix A: one per camera ray (structured light).

The volume is held as x (T, R, D): T time steps, R rays, D depth samples along each ray; every
product with A or with a D x D matrix is one matmul over all T*R rays together. Per-row
patterns (m, D, H) give each row of the H x W grid of rays (R = H W, row-major) its own A:
the same algebra, batched over rows (engine.operators.structured_light.code_apply).

`ConstraintSolve` is the one piece of linear algebra: for a right-hand side r it returns
    x = argmin_x  1/2 ||x||_M^2 - r.x + 1/(2 eps) ||A_a x - b||^2       (eps > 0)
or the same with A_a x = b as a constraint (eps = 0), where A_a = A diag(a) is A with each
ray's attenuation factors a (R, D) in (0, 1] (None: 1). With S = A_a M^-1 A_a^T (m x m):
    lambda = (S + eps I)^+ (A_a M^-1 r - b),   x = M^-1 (r - A_a^T lambda).
Without attenuation S is one m x m matrix for every ray (its eigendecomposition is done once);
with it S is per ray, built and decomposed once per attenuation update.

`cs_admm` solves, per ray and jointly over time,
    min  w_value sum(x) + w_gradient ||D x||_1 + w_time ||D_t x||_1,   x >= 0,
    s.t. A_a x = b   (or + 1/(2 weight) ||A_a x - b||^2 in the penalised form),
by ADMM with splits z1 = x (nonnegativity and the value term), z2 = D x (differences along the
ray) and z3 = D_t x (differences in time). The temporal split is linearised (a proximal term
tau ||x - x_k||^2 with tau >= ||D_t||^2), so the x-step stays per ray and time step and
M = (1 + tau) I + D^T D. The penalty is per ray and balanced by the primal/dual residuals
(Boyd et al. 2011, 3.4.1): no penalty to hand-tune, and empty rays do not slow dense ones.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from engine.operators.differences import difference, difference_adjoint, difference_norm_sq
from engine.operators.structured_light import Sided, by_rows, ray_adjoint, ray_forward
from engine.priors.base import soft_threshold
from engine.solvers.common import fista_momentum, penalty_factor, reference_norm, x_of
from engine.solvers.driver import ProgressCallback, Trace, run_iterations, stable_kernel

# ADMM converges for a fixed penalty; balancing it only early keeps that guarantee
BALANCE_EVERY, BALANCE_UNTIL = 10, 100


def balancing_step(k: jax.Array) -> jax.Array:
    """Whether step k rebalances the penalty: every BALANCE_EVERY steps, only early on."""
    return ((k % BALANCE_EVERY) == BALANCE_EVERY - 1) & (k < BALANCE_UNTIL)


def diff_depth(x: jax.Array) -> jax.Array:
    return difference(x, -1, "valid")


def diff_depth_adjoint(g: jax.Array) -> jax.Array:
    return difference_adjoint(g, -1, "valid")


def diff_time(x: jax.Array) -> jax.Array:
    return difference(x, 0, "valid")


def diff_time_adjoint(g: jax.Array) -> jax.Array:
    return difference_adjoint(g, 0, "valid")


def depth_gram(depth: int) -> np.ndarray:
    d = np.diff(np.eye(depth), axis=0)
    return d.T @ d


def _pseudo_inverse_eig(s: np.ndarray) -> np.ndarray:
    """Eigenvalues below round-off of the largest are dropped (a rank-deficient A)."""
    cutoff = s.max(axis=-1, keepdims=True) * s.shape[-1] * 1e-12
    return np.where(s > cutoff, s, 0.0)


def _as_array(attenuation, dtype):
    if attenuation is None:
        return None
    if isinstance(attenuation, Sided):
        return Sided(jnp.asarray(attenuation.factors, dtype), jnp.asarray(attenuation.sides, dtype))
    return jnp.asarray(attenuation, dtype)


def restrict(attenuation, patterns_kept):
    """The attenuation of a subset of the patterns (indices into the m patterns)."""
    if isinstance(attenuation, Sided):
        return Sided(attenuation.factors, attenuation.sides[:, patterns_kept])
    return attenuation


def _per_pattern(attenuation) -> np.ndarray:
    """(..., D) or Sided -> the factors as (..., m, D) (or (..., 1, D) when shared)."""
    if isinstance(attenuation, Sided):
        factors = np.asarray(attenuation.factors, np.float64)
        return np.einsum("...gd,gk->...kd", factors, np.asarray(attenuation.sides, np.float64))
    return np.asarray(attenuation, np.float64)[..., None, :]


class XStep(NamedTuple):
    """The arrays of one x-step (a pytree, so compiled loops take it as data). Fused: k, c set
    and the rest unused; otherwise the general form with s, v shared (m,), per row (H, m) or
    per ray (T, R, m)."""

    a: jax.Array  # (m, D) or per row (m, D, H)
    m_inv: jax.Array  # (D, D)
    attenuation: jax.Array | Sided | None  # (T, R, D), Sided, or None
    s: jax.Array  # (m,), (H, m) or (T, R, m): eigenvalues of S
    v: jax.Array  # (m, m), (H, m, m) or (T, R, m, m)
    cutoff: jax.Array
    k: jax.Array | None = None  # fused: x = r @ k + c, k (D, D) or per row (H, D, D)
    c: jax.Array | None = None


def _per_ray_eig(a64, m_inv, attenuation, chunk: int = 2048):
    chol = np.linalg.cholesky(m_inv)  # M^-1 = L L^T, so S = (A_a L)(A_a L)^T
    m, depth = a64.shape[:2]
    factors = _per_pattern(attenuation)  # (T, R, m or 1, D)
    shape = factors.shape[:-2]
    rays = shape[-1]
    flat = factors.reshape(-1, factors.shape[-2], depth)
    per_row = a64.ndim == 3
    rows = a64.transpose(2, 0, 1) if per_row else None  # (H, m, D)
    s_all, v_all = [], []
    for start in range(0, len(flat), chunk):
        block = flat[start : start + chunk]
        if per_row:  # each ray's row code: ray r of the row-major grid is in row r // W
            ray = np.arange(start, start + len(block)) % rays
            a = rows[ray // (rays // rows.shape[0])]
        else:
            a = a64[None]
        f = ((a * block).reshape(-1, depth) @ chol).reshape(-1, m, depth)
        s, v = np.linalg.eigh(f @ f.transpose(0, 2, 1))
        s_all.append(s)
        v_all.append(v)
    return np.concatenate(s_all).reshape(*shape, m), np.concatenate(v_all).reshape(*shape, m, m)


def make_x_step(patterns, m_matrix, attenuation, dtype, fused_b=None) -> XStep:
    """The x-step for these patterns, metric M and attenuation (None: none). With fused_b (the
    data) and no attenuation, the constrained x-step is folded into x = K r + c."""
    a64 = np.asarray(patterns, np.float64)
    m_inv = np.linalg.inv(m_matrix)
    if attenuation is None and a64.ndim == 3:  # one S per row
        rows = a64.transpose(2, 0, 1)
        s, v = np.linalg.eigh(rows @ m_inv @ rows.transpose(0, 2, 1))
    elif attenuation is None:
        s, v = np.linalg.eigh(a64 @ m_inv @ a64.T)
    else:
        s, v = _per_ray_eig(a64, m_inv, attenuation)
    s = _pseudo_inverse_eig(s)
    xs = XStep(
        a=jnp.asarray(a64, dtype),
        m_inv=jnp.asarray(m_inv, dtype),
        attenuation=_as_array(attenuation, dtype),
        s=jnp.asarray(s, dtype),
        v=jnp.asarray(v, dtype),
        cutoff=jnp.asarray(float(np.max(s)) * len(a64) * 1e-12, dtype),
    )
    if fused_b is None or attenuation is not None:
        return xs
    m, depth = a64.shape[:2]
    if a64.ndim == 3:  # row h's K from D unit rays in row h: a (1, H D, D) grid of rays
        rows = a64.shape[2]
        unit = jnp.tile(jnp.eye(depth, dtype=dtype), (rows, 1))[None]
        k = x_step_apply(xs, unit, jnp.zeros((1, rows * depth, m), dtype), 0.0)
        k = k.reshape(rows, depth, depth)
    else:
        k = x_step_apply(xs, jnp.eye(depth, dtype=dtype), jnp.zeros((depth, m), dtype), 0.0)
    c = x_step_apply(xs, jnp.zeros((*fused_b.shape[:-1], depth), dtype), fused_b, 0.0)
    return xs._replace(k=k, c=c)


def forward(xs: XStep, x):
    """A_a x for every ray: (..., D) -> (..., m)."""
    return ray_forward(xs.a, xs.attenuation, x)


def adjoint(xs: XStep, lam):
    """A_a^T lam for every ray: (..., m) -> (..., D)."""
    return ray_adjoint(xs.a, xs.attenuation, lam)


def _inverse_s(xs: XStep, q, eps):
    shifted = xs.s + eps
    inv = jnp.where(shifted > xs.cutoff, 1.0 / jnp.where(shifted > 0, shifted, 1.0), 0.0)
    if xs.s.ndim == 1:  # one S for every ray
        return ((q @ xs.v) * inv) @ xs.v.T
    if xs.s.ndim == 2:  # one S per row of rays
        rows = xs.s.shape[0]
        qv = jnp.matmul(by_rows(q, rows), xs.v)
        return jnp.matmul(qv * inv[:, None, :], jnp.swapaxes(xs.v, 1, 2)).reshape(q.shape)
    qv = jnp.einsum("...m,...mk->...k", q, xs.v)
    return jnp.einsum("...k,...mk->...m", qv * inv, xs.v)


def x_step_apply(xs: XStep, r, b, eps):
    if xs.k is not None:
        if xs.k.ndim == 3:  # per row
            return jnp.matmul(by_rows(r, xs.k.shape[0]), xs.k).reshape(r.shape) + xs.c
        return r @ xs.k + xs.c
    p = r @ xs.m_inv
    lam = _inverse_s(xs, forward(xs, p) - b, eps)
    return p - adjoint(xs, lam) @ xs.m_inv


@dataclass(frozen=True)
class CsWeights:
    value: float
    gradient: float
    time: float = 0.0
    data: float | None = None  # None: the data are a constraint; a number: the penalised form


class AdmmState(NamedTuple):
    x: jax.Array
    z1: jax.Array
    u1: jax.Array
    z2: jax.Array
    u2: jax.Array
    z3: jax.Array
    u3: jax.Array
    rho: jax.Array  # (1, R, 1): one penalty per ray, shared over time
    k: jax.Array


def _ray_sum(v):
    """Sum of squares per ray over time and depth: (T', R, D') -> (1, R, 1)."""
    return jnp.sum(v * v, axis=(0, 2), keepdims=True)


@cache
def _admm_step(coupled: bool, penalised: bool):
    """One step function per configuration, so its compiled loop is reused across calls."""

    @stable_kernel
    def step(state: AdmmState, data):
        b, xs, w1, w2, w3, tau, b_norm = data
        r = (state.z1 - state.u1) + diff_depth_adjoint(state.z2 - state.u2)
        if coupled:
            g = diff_time(state.x) - (state.z3 - state.u3)
            r = r + tau * state.x - diff_time_adjoint(g)
        x = x_step_apply(xs, r, b, state.rho if penalised else 0.0)
        dx = diff_depth(x)
        z1 = jnp.maximum(x + state.u1 - w1 / state.rho, 0.0)
        z2 = soft_threshold(dx + state.u2, w2 / state.rho)
        u1, u2 = state.u1 + x - z1, state.u2 + dx - z2
        z3, u3, tx = state.z3, state.u3, None
        if coupled:
            tx = diff_time(x)
            z3 = soft_threshold(tx + state.u3, w3 / state.rho)
            u3 = state.u3 + tx - z3

        def balance_factor():
            primal = _ray_sum(x - z1) + _ray_sum(dx - z2)
            dual_vec = (z1 - state.z1) + diff_depth_adjoint(z2 - state.z2)
            if coupled:
                primal = primal + _ray_sum(tx - z3)
                dual_vec = dual_vec + diff_time_adjoint(z3 - state.z3)
            dual = state.rho**2 * _ray_sum(dual_vec)
            return penalty_factor(primal, dual, state.rho.dtype)

        balance = balancing_step(state.k)
        # the residuals cost several passes over the volume: only on the steps that use them
        factor = jax.lax.cond(balance, balance_factor, lambda: jnp.ones_like(state.rho))
        u1, u2, u3 = u1 / factor, u2 / factor, u3 / factor
        residual = jnp.linalg.norm(forward(xs, z1) - b) / b_norm
        new = AdmmState(x, z1, u1, z2, u2, z3, u3, state.rho * factor, state.k + 1)
        return new, residual, jnp.asarray(jnp.nan, b.dtype)

    return step


def _x_of(state: AdmmState) -> jax.Array:
    # z1, not x: with m = D the constrained x-step returns the same x every step while z1 (the
    # nonnegative, thresholded copy) still moves
    return state.z1


def cs_admm(
    xs: XStep,
    b: jax.Array,
    weights: CsWeights,
    max_iter: int,
    tol: float | None,
    x0: jax.Array | None = None,
    time_budget_s: float | None = None,
    progress: ProgressCallback | None = None,
) -> tuple[jax.Array, Trace]:
    """b (T, R, m) -> x (T, R, D) >= 0; see the module docstring. With weights.time > 0 and
    T > 1, xs must be built with M = (1 + tau) I + D^T D, tau = ||D_t||^2 (difference_norm_sq)."""
    dtype = b.dtype
    frames, rays = b.shape[:2]
    depth = xs.a.shape[1]
    coupled = weights.time > 0 and frames > 1
    penalised = weights.data is not None
    scale = 1.0 if weights.data is None else float(weights.data)
    w1, w2, w3 = (
        jnp.asarray(w * scale, dtype) for w in (weights.value, weights.gradient, weights.time)
    )
    tau = jnp.asarray(difference_norm_sq(frames, "valid") if coupled else 0.0, dtype)
    b_norm = reference_norm(b)
    x_init = jnp.zeros((frames, rays, depth), dtype) if x0 is None else jnp.asarray(x0, dtype)
    z3 = diff_time(x_init) if coupled else jnp.zeros((0, rays, depth), dtype)
    top = max(weights.value, weights.gradient, weights.time) * scale
    state = AdmmState(
        x=x_init,
        z1=jnp.maximum(x_init, 0.0),
        u1=jnp.zeros_like(x_init),
        z2=diff_depth(x_init),
        u2=jnp.zeros((frames, rays, depth - 1), dtype),
        z3=z3,
        u3=jnp.zeros_like(z3),
        rho=_initial_penalty(xs, b, top),
        k=jnp.asarray(0, jnp.int32),
    )
    final, trace = run_iterations(
        "per_ray_admm",
        _admm_step(coupled, penalised),
        _x_of,
        state,
        (b, xs, w1, w2, w3, tau, b_norm),
        max_iter=max_iter,
        tol=tol,
        time_budget_s=time_budget_s,
        progress=progress,
        reuse=True,
    )
    rho = np.asarray(final.rho).ravel()
    trace.notes["penalty_per_ray"] = {
        "min": float(rho.min()),
        "median": float(np.median(rho)),
        "max": float(rho.max()),
    }
    return final.z1, trace


def _initial_penalty(xs: XStep, b, weight: float):
    """Per ray, so that the first thresholds (weight / rho) are a tenth of the RMS of the ray's
    minimum-M-norm solution: the scale of the data, not a number to tune; the residual
    balancing moves each ray from there."""
    rays = b.shape[1]
    x = x_step_apply(
        xs._replace(k=None, c=None), jnp.zeros((*b.shape[:-1], xs.a.shape[1]), b.dtype), b, 0.0
    )
    rms = jnp.sqrt(jnp.mean(x * x, axis=(0, 2), keepdims=True))
    level = jnp.where(rms > 0, rms, jnp.maximum(jnp.max(rms), jnp.finfo(b.dtype).tiny))
    return jnp.broadcast_to(max(weight, 1e-12) / (0.1 * level), (1, rays, 1)).astype(b.dtype)


class FistaState(NamedTuple):
    x: jax.Array
    z: jax.Array  # the extrapolated point the next step starts from
    t: jax.Array


def _nnls_step(state: FistaState, data):
    b, xs, step_size, b_norm = data
    x_new = jnp.maximum(state.z - step_size * adjoint(xs, forward(xs, state.z) - b), 0.0)
    z_new, t_new = fista_momentum(x_new, state.x, state.t)
    res = jnp.linalg.norm(forward(xs, x_new) - b) / b_norm
    return FistaState(x_new, z_new, t_new), res, 0.5 * res**2


def nnls_rays(
    xs: XStep,
    b: jax.Array,
    max_iter: int,
    tol: float | None,
    x0: jax.Array | None = None,
    progress: ProgressCallback | None = None,
    time_budget_s: float | None = None,
) -> tuple[jax.Array, Trace]:
    """min ||A_a x - b||^2, x >= 0, per ray: FISTA with the nonnegativity projection, from 0
    (or x0). Step 1 / ||A||^2: valid for every ray, as a <= 1."""
    dtype = b.dtype
    # ||A||^2 exactly: A is m x D and small, so its SVD costs less than compiling the engine's
    # power-iteration loop would for every job (per-row codes: the largest row's)
    a64 = np.asarray(xs.a, np.float64)
    stack = a64.transpose(2, 0, 1) if a64.ndim == 3 else a64[None]
    norm_sq = float(np.max(np.linalg.norm(stack, 2, axis=(1, 2)))) ** 2
    step_size = jnp.asarray(1.0 / max(norm_sq, float(np.finfo(np.float64).tiny)), dtype)
    b_norm = reference_norm(b)
    start = jnp.zeros((*b.shape[:-1], xs.a.shape[1]), dtype) if x0 is None else x0
    final, trace = run_iterations(
        "per_ray_nnls_fista",
        _nnls_step,
        x_of,
        FistaState(start, start, jnp.asarray(1.0, dtype)),
        (b, xs._replace(k=None, c=None), step_size, b_norm),
        max_iter=max_iter,
        tol=tol,
        progress=progress,
        time_budget_s=time_budget_s,
        reuse=True,
        has_objective=True,
    )
    trace.step_size = float(step_size)
    return final.x, trace


def min_norm_least_squares(patterns, attenuation, b: jax.Array) -> jax.Array:
    """argmin ||x|| among the least-squares solutions of A_a x = b: the x-step with M = I, r = 0."""
    depth = np.shape(patterns)[1]
    xs = make_x_step(patterns, np.eye(depth), attenuation, b.dtype)
    return x_step_apply(xs, jnp.zeros((*b.shape[:-1], depth), b.dtype), b, 0.0)


def patterns_only(patterns, attenuation, dtype) -> XStep:
    """An XStep that carries A and the attenuation only (for the NNLS iteration)."""
    return XStep(
        a=jnp.asarray(patterns, dtype),
        m_inv=None,
        attenuation=_as_array(attenuation, dtype),
        s=None,
        v=None,
        cutoff=None,
    )
