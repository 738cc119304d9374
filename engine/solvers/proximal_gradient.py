"""FISTA: accelerated proximal gradient on 0.5||Ax - y||^2 + prior(x), with jaxopt's
ProximalGradient doing the update and a fixed step 1/L from the power-iteration estimate."""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from engine.operators.base import LinearOperator
from engine.priors.base import Prior
from engine.solvers.common import data_misfit, lipschitz, relative_residual, x_of
from engine.solvers.driver import ProgressCallback, Trace, run_iterations


class JaxoptState(NamedTuple):
    x: jax.Array
    inner: Any  # jaxopt's ProximalGradientState (momentum, step, iteration count)


def fista(
    op: LinearOperator,
    y,
    prior: Prior | None = None,
    max_iter: int = 500,
    tol: float | None = None,
    time_budget_s: float | None = None,
    progress: ProgressCallback | None = None,
    x0=None,
    accelerate: bool = True,
) -> tuple[jnp.ndarray, Trace]:
    from engine.solvers._jaxopt import ProximalGradient  # jaxopt (+ scipy.optimize) costs 0.5 s

    y = jnp.asarray(y, op.dtype)
    step_size = 1.0 / lipschitz(op)

    def fun(x, data):
        return data_misfit(op, x, data)

    def prox(x, _hyper, scaling):
        return x if prior is None else prior.prox(x, scaling)

    solver = ProximalGradient(
        fun=fun, prox=prox, stepsize=step_size, maxiter=max_iter, acceleration=accelerate, tol=0.0
    )
    x0 = jnp.zeros(op.in_shape, op.dtype) if x0 is None else jnp.asarray(x0, op.dtype)

    def step(state: JaxoptState, data):
        x, inner = solver.update(state.x, state.inner, None, data)
        objective = data_misfit(op, x, data)
        if prior is not None:
            objective = objective + prior.value(x)
        return JaxoptState(x, inner), relative_residual(op, x, data), objective

    final, trace = run_iterations(
        "fista" if accelerate else "ista",
        step,
        x_of,
        JaxoptState(x0, solver.init_state(x0, None, y)),
        y,
        max_iter=max_iter,
        tol=tol,
        time_budget_s=time_budget_s,
        progress=progress,
        has_objective=True,
    )
    trace.step_size = step_size
    return final.x, trace
