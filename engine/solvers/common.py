"""What the generic solvers share: the data term, step sizes from the norm estimate."""

from __future__ import annotations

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


def fista_momentum(x_new, x_old, t):
    """FISTA's extrapolation (Beck and Teboulle 2009): the next point to step from,
    x_new + ((t - 1) / t_next) (x_new - x_old), and t_next."""
    t_next = (1.0 + jnp.sqrt(1.0 + 4.0 * t * t)) / 2.0
    return x_new + ((t - 1.0) / t_next) * (x_new - x_old), t_next


def relative_to(norm, reference):
    """norm / reference, and norm itself where the reference is 0 (an all-zero capture): never
    a NaN."""
    return jnp.where(reference > 0, norm / jnp.where(reference > 0, reference, 1.0), norm)


def relative_residual(op: LinearOperator, x: jax.Array, y: jax.Array) -> jax.Array:
    return relative_to(jnp.linalg.norm(op.forward(x) - y), jnp.linalg.norm(y))


def cg_step(apply, state, tiny):
    """One conjugate-gradient step for apply(x) = b, state (x, r, p, r.r)."""
    x, r, p, rr = state
    ap = apply(p)
    alpha = rr / jnp.maximum(jnp.vdot(p, ap).real, tiny)
    x, r = x + alpha * p, r - alpha * ap
    rr_new = jnp.vdot(r, r).real
    return x, r, r + (rr_new / jnp.maximum(rr, tiny)) * p, rr_new


def cg_fixed(apply, rhs, x0, steps: int):
    """A fixed number of warm-started CG steps (an inexact inner solve), jit-friendly."""
    tiny = jnp.finfo(x0.dtype).tiny
    r = rhs - apply(x0)
    start = (x0, r, r, jnp.vdot(r, r).real)
    return jax.lax.fori_loop(0, steps, lambda _, c: cg_step(apply, c, tiny), start)[0]
