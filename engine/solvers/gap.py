"""Generalized alternating projection (GAP) with a plug-in denoiser, plain or accelerated.

For an operator whose A A^T is diagonal (coded exposure), the projection onto {x : A x = y}
is exact: x + A^T ((y - A x) / diag(A A^T)). The accelerated form (Liu et al., PnP-SCI) adds
the running sum of residuals back, y1 += y - A x, and projects onto y1 instead.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from engine.operators.coded_exposure import CodedExposure
from engine.solvers.driver import ProgressCallback, Trace, run_iterations


def gap_denoise(
    op: CodedExposure,
    y: jax.Array,
    denoise: Callable[[jax.Array], jax.Array],
    max_iter: int,
    accelerate: bool = True,
    tol: float | None = None,
    time_budget_s: float | None = None,
    progress: ProgressCallback | None = None,
) -> tuple[jax.Array, Trace]:
    gram = op.gram_diagonal()
    # Pixels no sub-frame ever sees carry no data; dividing by 1 leaves them to the prior.
    gram = jnp.where(gram > 0, gram, jnp.ones_like(gram))

    def step(state):
        x, y1 = state
        yb = op.forward(x)
        residual = y - yb
        if accelerate:
            y1 = y1 + residual
            x = x + op.adjoint((y1 - yb) / gram)
        else:
            x = x + op.adjoint(residual / gram)
        return (denoise(x), y1), jnp.linalg.norm(residual)

    state = (op.adjoint(y), jnp.zeros_like(y))
    (x, _), trace = run_iterations(
        "gap_accelerated" if accelerate else "gap",
        step,
        lambda s: s[0],
        state,
        max_iter=max_iter,
        tol=tol,
        time_budget_s=time_budget_s,
        progress=progress,
    )
    trace.step_size = 1.0  # exact projection: (A A^T)^{-1} is applied, no step to choose
    return x, trace
