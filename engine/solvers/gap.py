"""Generalized alternating projection (GAP) with a plug-in denoiser, plain or accelerated.

For an operator whose A A^T is diagonal (coded exposure), the projection onto {x : A x = y}
is exact: x + A^T ((y - A x) / diag(A A^T)). The accelerated form (Liu et al., PnP-SCI) adds
the running sum of residuals back, y1 += y - A x, and projects onto y1 instead.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from engine.operators.coded_exposure import CodedExposure
from engine.priors.tv import tv_denoise_per_frame
from engine.solvers.driver import ProgressCallback, Trace, run_iterations


def _iterate(state):
    return state[0]


@functools.cache
def _gap_tv_step(accelerate: bool, tv_iterations: int):
    """One GAP iteration with per-frame TV; tv_iterations 0 means no denoiser (weight 0).

    It reports the relative residual ||y - A x|| / ||y|| of the iterate it starts from.
    """

    def step(state, data):
        x, y1 = state
        mask, y, gram, weight, y_norm = data
        op = CodedExposure(mask, snapshots=y.shape[0])
        yb = op.forward(x)
        residual = y - yb
        if accelerate:
            y1 = y1 + residual
            x = x + op.adjoint((y1 - yb) / gram)
        else:
            x = x + op.adjoint(residual / gram)
        if tv_iterations > 0:
            x = tv_denoise_per_frame(x, weight, tv_iterations)
        return (x, y1), jnp.linalg.norm(residual) / y_norm, jnp.nan

    return step


def gap_tv(
    mask: jax.Array,
    y: jax.Array,
    weight: float,
    tv_iterations: int,
    max_iter: int,
    accelerate: bool = True,
    tol: float | None = None,
    time_budget_s: float | None = None,
    progress: ProgressCallback | None = None,
) -> tuple[jax.Array, Trace]:
    op = CodedExposure(mask, snapshots=y.shape[0])
    gram = op.gram_diagonal()
    # Pixels no sub-frame ever sees carry no data; dividing by 1 leaves them to the prior.
    gram = jnp.where(gram > 0, gram, jnp.ones_like(gram))
    step = _gap_tv_step(accelerate, tv_iterations if weight > 0 else 0)
    y_norm = jnp.linalg.norm(y)
    y_norm = jnp.where(y_norm > 0, y_norm, jnp.ones_like(y_norm))
    data = (op.mask, y, gram, jnp.asarray(weight if weight > 0 else 1.0, y.dtype), y_norm)
    (x, _), trace = run_iterations(
        "gap_accelerated" if accelerate else "gap",
        step,
        _iterate,
        (op.adjoint(y), jnp.zeros_like(y)),
        data,
        max_iter=max_iter,
        tol=tol,
        time_budget_s=time_budget_s,
        progress=progress,
        reuse=True,
    )
    trace.step_size = 1.0  # exact projection: (A A^T)^{-1} is applied, no step to choose
    return x, trace
