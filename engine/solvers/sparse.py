"""L1 sparse recovery by continuation: solve for a decreasing sequence of weights, each warm
started from the last, down to the final weight, then debias on the support found.

With no noise the right final weight is ~0 (the discrepancy principle with sigma = 0), which a
single FISTA run reaches far too slowly; continuation gets there in a few short stages.
"""

from __future__ import annotations

import jax.numpy as jnp

from engine.operators.base import LinearOperator
from engine.priors.base import L1
from engine.solvers.driver import Trace
from engine.solvers.least_squares import debias
from engine.solvers.proximal_gradient import fista
from engine.solvers.splitting import admm, pdhg


def _stage(solver: str, op, y, weight: float, iterations: int, tol: float, x0, transform=None):
    if solver == "fista":
        return fista(op, y, L1(weight, transform), max_iter=iterations, tol=tol, x0=x0)
    if transform is not None:
        raise ValueError("a sparsifying transform is supported with solver 'fista' only")
    if solver == "admm":
        return admm(op, y, L1(weight), max_iter=iterations, tol=tol, x0=x0)
    if solver == "pdhg":
        return pdhg(op, y, l1_weight=weight, max_iter=iterations, tol=tol, x0=x0)
    raise ValueError(f"unknown L1 solver {solver!r}; use fista, admm or pdhg")


def l1_continuation(
    op: LinearOperator,
    y,
    final_weight: float | None = None,
    stages: int = 8,
    iterations_per_stage: int = 300,
    tol: float = 1e-7,
    debias_result: bool = True,
    solver: str = "fista",
    transform: LinearOperator | None = None,
    x0=None,
    final_ratio: float = 1e-6,
) -> tuple[jnp.ndarray, Trace]:
    """Continuation from half of max|A^T y| (in the transform) down to final_weight, or to
    final_ratio of the start when none is given."""
    y = jnp.asarray(y, op.dtype)
    aty = op.adjoint(y)
    start = 0.5 * float(jnp.max(jnp.abs(aty if transform is None else transform.forward(aty))))
    final = start * final_ratio if final_weight is None else final_weight
    if start > 0:
        weights = [start * (final / start) ** (s / (stages - 1)) for s in range(stages)]
    else:
        weights = [0.0]
    x = x0
    total = Trace(solver=f"{solver}_l1_continuation")
    for weight in weights:
        x, trace = _stage(solver, op, y, weight, iterations_per_stage, tol, x, transform)
        total.absorb(trace)
        total.step_size = trace.step_size
    total.stop_reason = f"{len(weights)} continuation stages down to weight {weights[-1]:.3g}"
    total.notes["weights"] = weights
    if debias_result and float(jnp.max(jnp.abs(x))) > 0:
        x, trace = debias(op, y, x)
        total.absorb(trace)
        total.stop_reason += ", then least squares on the support"
    return x, total
