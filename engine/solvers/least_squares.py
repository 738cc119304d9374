"""Linear least squares: CG on the (damped) normal equations, LSQR (Paige & Saunders), and
debiasing on a support (least squares restricted to the nonzeros a sparse solver found)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from engine.operators.base import LinearOperator
from engine.solvers.common import cg_start, cg_step, relative_residual, x_of
from engine.solvers.driver import ProgressCallback, Trace, run_iterations


def cg_normal(
    op: LinearOperator,
    y,
    damp: float = 0.0,
    max_iter: int = 200,
    tol: float | None = 1e-10,
    progress: ProgressCallback | None = None,
    support=None,
    x0=None,
) -> tuple[jax.Array, Trace]:
    """Solve (S A^T A S + damp^2 I) x = S A^T y by conjugate gradients (S: optional support)."""
    y = jnp.asarray(y, op.dtype)
    s = None if support is None else jnp.asarray(support, op.dtype)

    def restrict(v):
        return v if s is None else v * s

    def normal(v):
        return restrict(op.adjoint(op.forward(restrict(v)))) + damp**2 * v

    x = jnp.zeros(op.in_shape, op.dtype) if x0 is None else restrict(jnp.asarray(x0, op.dtype))
    tiny = jnp.finfo(op.dtype).tiny

    def step(state, data):
        state = cg_step(normal, state, tiny)
        return state, relative_residual(op, state.x, data), jnp.sqrt(state.rr)

    final, trace = run_iterations(
        "cg",
        step,
        x_of,
        cg_start(normal, restrict(op.adjoint(y)), x),
        y,
        max_iter=max_iter,
        tol=tol,
        progress=progress,
        has_objective=True,
    )
    trace.notes["objective"] = "norm of the normal-equation residual"
    return final.x, trace


class LsqrState(NamedTuple):
    x: jax.Array
    u: jax.Array  # the Golub-Kahan vectors
    v: jax.Array
    w: jax.Array  # the search direction
    alpha: jax.Array
    phibar: jax.Array  # the residual norm estimate
    rhobar: jax.Array


def lsqr(
    op: LinearOperator,
    y,
    damp: float = 0.0,
    max_iter: int = 200,
    tol: float | None = 1e-10,
    progress: ProgressCallback | None = None,
) -> tuple[jax.Array, Trace]:
    """min ||A x - y||^2 + damp^2 ||x||^2 by LSQR (Golub-Kahan bidiagonalisation)."""
    y = jnp.asarray(y, op.dtype)
    tiny = jnp.finfo(op.dtype).tiny

    def safe_div(a, b):
        return a / jnp.maximum(b, tiny)

    beta = jnp.linalg.norm(y)
    u = safe_div(y, beta)
    v = op.adjoint(u)
    alpha = jnp.linalg.norm(v)
    v = safe_div(v, alpha)
    state = LsqrState(jnp.zeros(op.in_shape, op.dtype), u, v, v, alpha, beta, alpha)

    def step(state: LsqrState, data):
        x, u, v, w = state.x, state.u, state.v, state.w
        alpha, phibar, rhobar = state.alpha, state.phibar, state.rhobar
        u = op.forward(v) - alpha * u
        beta = jnp.linalg.norm(u)
        u = safe_div(u, beta)
        v_next = op.adjoint(u) - beta * v
        alpha_next = jnp.linalg.norm(v_next)
        v_next = safe_div(v_next, alpha_next)
        rhobar1 = jnp.sqrt(rhobar**2 + damp**2)  # damping folded in as in Paige & Saunders
        phibar = safe_div(rhobar, rhobar1) * phibar
        rho = jnp.sqrt(rhobar1**2 + beta**2)
        c, s = safe_div(rhobar1, rho), safe_div(beta, rho)
        theta = s * alpha_next
        rhobar = -c * alpha_next
        phi = c * phibar
        phibar = s * phibar
        x = x + safe_div(phi, rho) * w
        w = v_next - safe_div(theta, rho) * w
        state = LsqrState(x, u, v_next, w, alpha_next, phibar, rhobar)
        return state, relative_residual(op, x, data), phibar

    final, trace = run_iterations(
        "lsqr",
        step,
        x_of,
        state,
        y,
        max_iter=max_iter,
        tol=tol,
        progress=progress,
        has_objective=True,
    )
    trace.notes["objective"] = "LSQR's estimate of the residual norm"
    return final.x, trace


def debias(op: LinearOperator, y, x, relative_threshold: float = 1e-3, max_iter: int = 200):
    """Least squares on the support of x (|x| above the threshold times max |x|)."""
    x = jnp.asarray(x)
    support = jnp.abs(x) > relative_threshold * jnp.max(jnp.abs(x))
    return cg_normal(op, y, support=support, max_iter=max_iter, x0=x)
