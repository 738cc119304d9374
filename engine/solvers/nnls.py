"""Nonnegative least squares for any operator: accelerated projected gradient (FISTA with the
nonnegativity prox). Many right-hand sides under one small dense A (camera rays, with or without
attenuation): engine.solvers.per_ray.nnls_rays, the same iteration batched over rays."""

from __future__ import annotations

import jax

from engine.operators.base import LinearOperator
from engine.priors.base import NonNegative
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
