"""Nonnegative least squares.

- `nnls`: any operator, accelerated projected gradient (FISTA with the nonnegativity prox).
- `nnls_batched`: one small dense A (m x D) shared by many right-hand sides (one per camera ray):
  the D x D Gram matrix and A^T Y are formed once for all rays, the step is 1/lambda_max(Gram)
  exactly, and every ray iterates together as one batched array.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from engine.operators.base import LinearOperator
from engine.priors.base import NonNegative
from engine.solvers.common import fista_momentum
from engine.solvers.driver import ProgressCallback, Trace
from engine.solvers.proximal_gradient import fista


def nnls(
    op: LinearOperator,
    y,
    max_iter: int = 500,
    tol: float | None = None,
    progress: ProgressCallback | None = None,
) -> tuple[jax.Array, Trace]:
    x, trace = fista(op, y, NonNegative(), max_iter=max_iter, tol=tol, progress=progress)
    trace.solver = "nnls_projected_fista"
    return x, trace


@partial(jax.jit, static_argnames=("iterations",))
def nnls_batched(a: jax.Array, y: jax.Array, iterations: int = 500) -> jax.Array:
    """argmin_{X >= 0} ||A X - Y||_F^2 column by column; a (m, D), y (m, P) -> (D, P)."""
    gram = a.T @ a
    aty = a.T @ y
    step = 1.0 / jnp.maximum(jnp.linalg.eigvalsh(gram)[-1], jnp.finfo(a.dtype).tiny)

    def body(_, carry):
        x, z, t = carry
        x_new = jnp.maximum(z - step * (gram @ z - aty), 0.0)
        z_new, t_new = fista_momentum(x_new, x, t)
        return x_new, z_new, t_new

    x0 = jnp.zeros((a.shape[1], y.shape[1]), a.dtype)
    return jax.lax.fori_loop(0, iterations, body, (x0, x0, jnp.asarray(1.0, a.dtype)))[0]
