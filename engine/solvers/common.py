"""What the generic solvers share: the data term, step sizes from the norm estimate."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from engine.operators.base import LinearOperator

# Power iteration approaches ||A||^2 from below; a 5% margin keeps 1/L a safe step.
NORM_SAFETY = 1.05


def lipschitz(op: LinearOperator) -> float:
    """Lipschitz constant of grad 0.5||Ax - y||^2, from the cached power-iteration estimate."""
    return max(op.norm_squared() * NORM_SAFETY, float(jnp.finfo(op.dtype).tiny))


def data_misfit(op: LinearOperator, x: jax.Array, y: jax.Array) -> jax.Array:
    r = op.forward(x) - y
    return 0.5 * jnp.vdot(r, r).real


def x_of(state) -> jax.Array:
    """The iterate of any solver state with an `x` field: the driver's x_of for them all (one
    module-level function, so a compiled loop that uses it can be reused)."""
    return state.x


# Residual balancing (Boyd et al. 2011, 3.4.1): the penalty doubles when the primal residual is
# over 10x the dual one and halves the other way round.
BALANCE_RATIO, BALANCE_FACTOR = 10.0, 2.0


def penalty_factor(primal_sq, dual_sq, dtype):
    """The factor on an ADMM penalty from the squared primal and dual residuals: up when the
    primal one is over BALANCE_RATIO times the dual, down the other way, else 1."""
    up = primal_sq > BALANCE_RATIO**2 * dual_sq
    down = dual_sq > BALANCE_RATIO**2 * primal_sq
    return jnp.where(up, BALANCE_FACTOR, jnp.where(down, 1.0 / BALANCE_FACTOR, 1.0)).astype(dtype)


def fista_momentum(x_new, x_old, t):
    """FISTA's extrapolation (Beck and Teboulle 2009): the next point to step from,
    x_new + ((t - 1) / t_next) (x_new - x_old), and t_next."""
    t_next = (1.0 + jnp.sqrt(1.0 + 4.0 * t * t)) / 2.0
    return x_new + ((t - 1.0) / t_next) * (x_new - x_old), t_next


def reference_norm(y) -> jax.Array:
    """||y||, or 1 where y is all zero (an all-zero capture): what every relative residual
    divides by, so none is ever a NaN; the residual of a zero target is then its absolute one."""
    norm = jnp.linalg.norm(y)
    return jnp.where(norm > 0, norm, jnp.ones_like(norm))


def relative_misfit(prediction, target, weights=None) -> jax.Array:
    """||(prediction - target) w|| / ||target w|| (w: which entries count, or their weights;
    None: all), guarded by reference_norm. The one relative residual of the engine."""
    if weights is not None:
        prediction, target = prediction * weights, target * weights
    return jnp.linalg.norm(prediction - target) / reference_norm(target)


@jax.jit
def operator_misfit(op, x: jax.Array, y: jax.Array, weights=None) -> jax.Array:
    """relative_misfit(op.forward(x), y, weights) in one compiled call: applied eagerly, an
    operator dispatches each of its per-frame slices (a coded-exposure snapshot's residual
    cost 3 ms, GAP-TV's 40 iterations 70 ms)."""
    return relative_misfit(op.forward(x), y, weights)


def relative_residual(op: LinearOperator, x: jax.Array, y: jax.Array) -> jax.Array:
    return relative_misfit(op.forward(x), y)


class CgState(NamedTuple):
    x: jax.Array
    r: jax.Array  # the residual b - apply(x)
    p: jax.Array  # the search direction
    rr: jax.Array  # r . r


def cg_start(apply, rhs, x0) -> CgState:
    r = rhs - apply(x0)
    return CgState(x0, r, r, jnp.vdot(r, r).real)


def cg_step(apply, state: CgState, tiny) -> CgState:
    """One conjugate-gradient step for apply(x) = b."""
    ap = apply(state.p)
    alpha = state.rr / jnp.maximum(jnp.vdot(state.p, ap).real, tiny)
    x, r = state.x + alpha * state.p, state.r - alpha * ap
    rr_new = jnp.vdot(r, r).real
    return CgState(x, r, r + (rr_new / jnp.maximum(state.rr, tiny)) * state.p, rr_new)


def cg_fixed(apply, rhs, x0, steps: int):
    """A fixed number of warm-started CG steps (an inexact inner solve), jit-friendly."""
    tiny = jnp.finfo(x0.dtype).tiny
    start = cg_start(apply, rhs, x0)
    return jax.lax.fori_loop(0, steps, lambda _, c: cg_step(apply, c, tiny), start).x
