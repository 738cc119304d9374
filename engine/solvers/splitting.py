"""Operator-splitting solvers for 0.5||Ax - y||^2 plus non-smooth terms.

- ADMM (scaled form) for one prior g: x-update by a few warm-started CG steps on
  (A^T A + rho I), z-update by g's prox; rho from ||A||^2, then residual balancing.
- PDHG (Chambolle & Pock) for L1 in an orthonormal transform plus TV under an operator, with an
  optional nonnegativity constraint; tau = sigma = 0.99 / ||K|| for the stacked K = [A; W; D].
"""

from __future__ import annotations

from functools import cache, partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from engine import live
from engine.operators.base import LinearOperator, is_array_pytree, stack
from engine.operators.differences import FiniteDifference
from engine.priors.base import Prior, soft_threshold
from engine.solvers.common import (
    NORM_SAFETY,
    cg_fixed,
    data_misfit,
    penalty_factor,
    relative_misfit,
    relative_residual,
    x_of,
)
from engine.solvers.driver import ProgressCallback, Trace, run_iterations, stable_kernel


class AdmmState(NamedTuple):
    x: jax.Array
    z: jax.Array  # the split copy the prior acts on
    u: jax.Array  # the scaled dual
    rho: jax.Array


def _z_of(state: AdmmState) -> jax.Array:
    return state.z


class PdhgState(NamedTuple):
    x: jax.Array
    x_bar: jax.Array  # the over-relaxed primal point
    v: tuple  # the dual, one part per block of K
    ax: jax.Array  # A x, kept so that A x_bar = 2 A x_new - A x costs no pass over A
    ax_bar: jax.Array  # A x_bar


class TvL1State(NamedTuple):
    x: jax.Array
    z1: jax.Array  # the split D x
    z2: jax.Array  # the split L x
    u1: jax.Array  # their scaled duals
    u2: jax.Array
    rho: jax.Array


def _report_penalty(trace: Trace, rho_initial: float, rho_final) -> None:
    """ADMM's step is 1 / rho; the report says where the balanced penalty started and ended."""
    trace.step_size = 1.0 / float(rho_final)
    trace.notes["rho_initial"] = rho_initial
    trace.notes["rho_final"] = float(rho_final)


def _run_kernel(name: str, kernel, state, problem, result=x_of, **stops) -> tuple:
    """run_iterations with the problem as data and the compiled loop reused, where every part
    of the problem is an array; an operator class of a caller's own (not registered by
    engine.operators.base.array_pytree) is closed over instead, compiled for this call.
    `result`: the iterate of a state (a module-level function)."""
    if is_array_pytree(problem):
        return run_iterations(name, kernel, result, state, problem, reuse=True, **stops)

    def step(st, _):
        return kernel(st, problem)

    return run_iterations(name, step, result, state, problem.y, **stops)


class AdmmProblem(NamedTuple):
    op: LinearOperator
    prior: Prior
    y: jax.Array
    aty: jax.Array


@cache
def _admm_step(cg_steps: int):
    """One ADMM step per CG length, the operator and the prior coming as data: CS-MUVI's
    rounds (a new flow operator each) reuse one compiled loop where each compiled afresh
    (11-12 s of a 28 s single_pixel wavelet video, every time)."""

    @stable_kernel
    def step(state: AdmmState, problem: AdmmProblem):
        op, rho = problem.op, state.rho

        def normal(v):
            return op.adjoint(op.forward(v)) + rho * v

        x = cg_fixed(normal, problem.aty + rho * (state.z - state.u), state.x, cg_steps)
        z = problem.prior.prox(x + state.u, 1.0 / rho)
        u = state.u + x - z
        primal_sq = jnp.sum((x - z) ** 2)
        dual_sq = rho**2 * jnp.sum((z - state.z) ** 2)
        factor = penalty_factor(primal_sq, dual_sq, rho.dtype)
        u = u / factor  # the scaled dual variable follows rho
        objective = data_misfit(op, z, problem.y) + problem.prior.value(z)
        return AdmmState(x, z, u, rho * factor), relative_residual(op, z, problem.y), objective

    return step


def admm(
    op: LinearOperator,
    y,
    prior: Prior,
    max_iter: int = 300,
    tol: float | None = None,
    time_budget_s: float | None = None,
    progress: ProgressCallback | None = None,
    cg_steps: int = 5,
    x0=None,
) -> tuple[jax.Array, Trace]:
    """min_x 0.5||Ax - y||^2 + prior(x), split as x = z.

    rho starts at ||A||^2 and is then balanced each iteration (Boyd et al. 2011, 3.4.1): doubled
    when the primal residual ||x - z|| is 10x the dual one rho ||z - z_old||, halved in the
    opposite case, so no penalty is hand-set."""
    y = jnp.asarray(y, op.dtype)
    rho0 = max(op.norm_squared(), float(jnp.finfo(op.dtype).tiny))
    zero = jnp.zeros(op.in_shape, op.dtype)
    start = zero if x0 is None else jnp.asarray(x0, op.dtype)
    state = AdmmState(start, start, zero, jnp.asarray(rho0, op.dtype))
    final, trace = _run_kernel(
        "admm",
        _admm_step(cg_steps),
        state,
        AdmmProblem(op, prior, y, op.adjoint(y)),
        result=_z_of,
        max_iter=max_iter,
        tol=tol,
        time_budget_s=time_budget_s,
        progress=progress,
        has_objective=True,
    )
    _report_penalty(trace, rho0, final.rho)
    return final.z, trace


class PdhgProblem(NamedTuple):
    """What a PDHG step reads, passed as data so one compiled loop serves every capture of the
    same shapes: the operators (pytrees) and the weights and steps as traced scalars."""

    op: LinearOperator
    l1_op: LinearOperator | None  # None: no L1 term
    y: jax.Array
    sigma: jax.Array
    tau: jax.Array
    l1_weight: jax.Array
    tv_weight: jax.Array


def _pdhg_diff(problem: PdhgProblem, tv_ndim: int | None) -> FiniteDifference | None:
    op = problem.op
    return None if tv_ndim is None else FiniteDifference(op.in_shape, tv_ndim, op.dtype)


def _pdhg_objective(problem: PdhgProblem, x, ax, diff, tv_isotropic) -> jax.Array:
    r = ax - problem.y
    value = 0.5 * jnp.vdot(r, r).real
    if problem.l1_op is not None:
        value = value + problem.l1_weight * jnp.sum(jnp.abs(problem.l1_op.forward(x)))
    if diff is not None:
        g = diff.forward(x)
        mag = jnp.sqrt(jnp.sum(g * g, axis=0)) if tv_isotropic else jnp.abs(g)
        value = value + problem.tv_weight * jnp.sum(mag)
    return value


@cache
def _pdhg_step(tv_ndim: int | None, tv_isotropic: bool, nonnegative: bool):
    """One PDHG step per configuration (the operators, weights and steps come in as data), so
    the driver reuses its compiled loop across weight candidates and captures."""

    @stable_kernel
    def step(state: PdhgState, problem: PdhgProblem):
        op, sigma, tau = problem.op, problem.sigma, problem.tau
        blocks = [op] + ([] if problem.l1_op is None else [problem.l1_op])
        diff = _pdhg_diff(problem, tv_ndim)
        if diff is not None:
            blocks.append(diff)
        # the dual, one part per block of K = [A; W; D]; A x_bar from the state: one forward
        # and one adjoint pass over A a step, where a dense A's passes are the step's cost
        forwards = [state.ax_bar] + [b.forward(state.x_bar) for b in blocks[1:]]
        parts = [v + sigma * f for v, f in zip(state.v, forwards, strict=True)]
        v = [(parts[0] - sigma * problem.y) / (1.0 + sigma)]  # conjugate of 0.5||. - y||^2
        if problem.l1_op is not None:
            v.append(jnp.clip(parts[1], -problem.l1_weight, problem.l1_weight))
        if diff is not None:
            p = parts[-1]
            if tv_isotropic:
                norm = jnp.sqrt(jnp.sum(p * p, axis=0))[None]
                v.append(p / jnp.maximum(1.0, norm / problem.tv_weight))
            else:
                v.append(jnp.clip(p, -problem.tv_weight, problem.tv_weight))
        back = sum(b.adjoint(part) for b, part in zip(blocks, v, strict=True))
        x_new = state.x - tau * back
        if nonnegative:
            x_new = jnp.maximum(x_new, 0.0)
        x_bar = 2.0 * x_new - state.x
        ax_new = op.forward(x_new)
        residual = relative_misfit(ax_new, problem.y)
        objective = _pdhg_objective(problem, x_new, ax_new, diff, tv_isotropic)
        state = PdhgState(x_new, x_bar, tuple(v), ax_new, 2.0 * ax_new - state.ax)
        return state, residual, objective

    return step


def _pdhg_problem(
    op: LinearOperator,
    y,
    l1_weight: float,
    l1_transform: LinearOperator | None,
    tv_weight: float,
    tv_ndim: int,
    x0,
    operator_norm: float | None,
) -> tuple[PdhgProblem, PdhgState, int | None, float]:
    """The problem as data, the starting state, the TV dimension (None: no TV term) and
    ||K||, power-iterated unless given."""
    y = jnp.asarray(y, op.dtype)
    l1_op = None
    if l1_weight > 0:
        from engine.operators.base import Identity

        l1_op = l1_transform or Identity(op.in_shape, op.dtype)
    ndim = tv_ndim if tv_weight > 0 else None
    blocks = [op] + ([] if l1_op is None else [l1_op])
    if ndim is not None:
        blocks.append(FiniteDifference(op.in_shape, ndim, op.dtype))
    if operator_norm is None:
        operator_norm = float(jnp.sqrt(stack(blocks).norm_squared() * NORM_SAFETY))
    tau = sigma = 0.99 / max(operator_norm, float(jnp.finfo(op.dtype).tiny))
    real = jnp.zeros((), op.dtype).real.dtype

    def scalar(value: float) -> jax.Array:
        return jnp.asarray(value, real)

    problem = PdhgProblem(
        op, l1_op, y, scalar(sigma), scalar(tau), scalar(l1_weight), scalar(tv_weight)
    )
    start = jnp.zeros(op.in_shape, op.dtype) if x0 is None else jnp.asarray(x0, op.dtype)
    dual = tuple(jnp.zeros(b.out_shape, op.dtype) for b in blocks)
    ax = op.forward(start)
    return problem, PdhgState(start, start, dual, ax, ax), ndim, operator_norm


def pdhg(
    op: LinearOperator,
    y,
    l1_weight: float = 0.0,
    l1_transform: LinearOperator | None = None,
    tv_weight: float = 0.0,
    tv_ndim: int = 2,
    tv_isotropic: bool = True,
    nonnegative: bool = False,
    max_iter: int = 500,
    tol: float | None = None,
    time_budget_s: float | None = None,
    progress: ProgressCallback | None = None,
    x0=None,
    operator_norm: float | None = None,
) -> tuple[jax.Array, Trace]:
    """min_x 0.5||Ax - y||^2 + l1_weight ||W x||_1 + tv_weight TV(x) [+ x >= 0].

    operator_norm: the stacked K's norm as an earlier run over the same blocks measured it
    (its trace.notes["operator_norm"]), so that fits under several weights power-iterate once."""
    problem, state, ndim, operator_norm = _pdhg_problem(
        op, y, l1_weight, l1_transform, tv_weight, tv_ndim, x0, operator_norm
    )
    tau = float(problem.tau)
    final, trace = _run_kernel(
        "pdhg",
        _pdhg_step(ndim, tv_isotropic, nonnegative),
        state,
        problem,
        max_iter=max_iter,
        tol=tol,
        time_budget_s=time_budget_s,
        progress=progress,
        has_objective=True,
    )
    trace.step_size = tau
    trace.notes["operator_norm"] = operator_norm
    return final.x, trace


@partial(jax.jit, static_argnames=("weighted", "tv_ndim", "tv_isotropic", "nonnegative"))
def _pdhg_sweep_chunk(
    states, problem, weights, iterations, weighted, tv_ndim, tv_isotropic, nonnegative
):
    step = _pdhg_step(tv_ndim, tv_isotropic, nonnegative)

    def one(state, weight):
        return step(state, problem._replace(**{weighted: weight}))[0]

    batched = jax.vmap(one)
    return jax.lax.fori_loop(0, iterations, lambda _, st: batched(st, weights), states)


def pdhg_sweep(
    op: LinearOperator,
    y,
    weighted: str,
    weights: tuple[float, ...],
    l1_weight: float = 0.0,
    l1_transform: LinearOperator | None = None,
    tv_weight: float = 0.0,
    tv_ndim: int = 2,
    tv_isotropic: bool = True,
    nonnegative: bool = False,
    iterations: int = 500,
    x0=None,
    chunk: int = 100,
) -> tuple[jax.Array, np.ndarray, dict]:
    """`pdhg` under each of several values of one weight (`weighted`: "l1_weight" or
    "tv_weight"), run side by side for a fixed number of iterations: one pass over A per step
    serves every value, where separate fits read a dense A once per value (single_pixel's
    weight choice, 6 values, a 64x64 image at 25 % in float64: 35 -> 10 s). The other
    weight keeps the value given; a value of 0 for the swept one is refused (it would drop
    its term). Returns the iterates stacked on a new first axis, whether each stayed finite
    (a value whose iterate did not is for the caller to discard), and notes (the operator
    norm, iterations run: fewer than asked when a finish was requested between chunks)."""
    if weighted not in ("l1_weight", "tv_weight") or min(weights) <= 0:
        raise ValueError(
            f"pdhg_sweep sweeps l1_weight or tv_weight over positive values, "
            f"not {weighted} over {weights}"
        )
    given = {"l1_weight": l1_weight, "tv_weight": tv_weight, weighted: max(weights)}
    problem, state, ndim, operator_norm = _pdhg_problem(
        op, y, given["l1_weight"], l1_transform, given["tv_weight"], tv_ndim, x0, None
    )
    if not is_array_pytree(problem):
        raise ValueError(f"pdhg_sweep takes operators registered by array_pytree, not {op!r}")
    real = problem.sigma.dtype
    values = jnp.asarray(weights, real)
    states = jax.tree_util.tree_map(
        lambda leaf: jnp.broadcast_to(leaf, (len(weights), *leaf.shape)), state
    )
    done = 0
    while done < iterations:
        n = min(chunk, iterations - done)
        states = _pdhg_sweep_chunk(
            states, problem, values, n, weighted, ndim, tv_isotropic, nonnegative
        )
        done += n
        if live.finishing():
            break
    x = states.x
    finite = np.asarray(jnp.all(jnp.isfinite(x.reshape(len(weights), -1)), axis=1))
    return x, finite, {"operator_norm": operator_norm, "iterations": done}


class TvL1Problem(NamedTuple):
    op: LinearOperator
    l1_op: LinearOperator
    y: jax.Array
    aty: jax.Array
    l1_weight: jax.Array
    tv_weight: jax.Array


def _shrink_tv(p, t):
    norm = jnp.sqrt(jnp.sum(p * p, axis=0))[None]
    return p * jnp.maximum(1.0 - t / jnp.maximum(norm, jnp.finfo(p.dtype).tiny), 0.0)


@cache
def _tv_l1_step(tv_ndim: int, cg_steps: int):
    """One admm_tv_l1 step per configuration, the operators and weights coming as data, so
    every round and capture of the same shapes reuses one compiled loop."""

    @stable_kernel
    def step(state: TvL1State, problem: TvL1Problem):
        op, l1_op, rho = problem.op, problem.l1_op, state.rho
        diff = FiniteDifference(op.in_shape, tv_ndim, op.dtype)

        def normal(v):
            split = diff.adjoint(diff.forward(v)) + l1_op.adjoint(l1_op.forward(v))
            return op.adjoint(op.forward(v)) + rho * split

        rhs = problem.aty + rho * (
            diff.adjoint(state.z1 - state.u1) + l1_op.adjoint(state.z2 - state.u2)
        )
        x = cg_fixed(normal, rhs, state.x, cg_steps)
        dx, lx = diff.forward(x), l1_op.forward(x)
        z1 = _shrink_tv(dx + state.u1, problem.tv_weight / rho)
        z2 = soft_threshold(lx + state.u2, problem.l1_weight / rho)
        u1, u2 = state.u1 + dx - z1, state.u2 + lx - z2
        primal_sq = jnp.sum((dx - z1) ** 2) + jnp.sum((lx - z2) ** 2)
        dual_sq = rho**2 * (
            jnp.sum(diff.adjoint(z1 - state.z1) ** 2) + jnp.sum(l1_op.adjoint(z2 - state.z2) ** 2)
        )
        factor = penalty_factor(primal_sq, dual_sq, rho.dtype)
        objective = (
            data_misfit(op, x, problem.y)
            + problem.tv_weight * jnp.sum(jnp.sqrt(jnp.sum(dx * dx, axis=0)))
            + problem.l1_weight * jnp.sum(jnp.abs(lx))
        )
        state = TvL1State(x, z1, z2, u1 / factor, u2 / factor, rho * factor)
        return state, relative_residual(op, x, problem.y), objective

    return step


def admm_tv_l1(
    op: LinearOperator,
    y,
    l1_op: LinearOperator,
    l1_weight: float,
    tv_weight: float,
    tv_ndim: int = 2,
    max_iter: int = 100,
    tol: float | None = None,
    time_budget_s: float | None = None,
    progress: ProgressCallback | None = None,
    cg_steps: int = 20,
    x0=None,
) -> tuple[jax.Array, Trace]:
    """min_x 0.5||Ax - y||^2 + tv_weight TV(x) + l1_weight ||L x||_1 for any linear L (a flow
    residual, say: L1 lets a wrong flow vector be violated outright where a quadratic would
    bend the frames to it). Split z1 = D x, z2 = L x; the x-step is warm-started CG on
    A^T A + rho (D^T D + L^T L), which spreads data along L's couplings far faster than
    gradient steps; rho starts at ||A||^2 and is then residual-balanced as in `admm`."""
    y = jnp.asarray(y, op.dtype)
    diff = FiniteDifference(op.in_shape, tv_ndim, op.dtype)
    rho0 = max(op.norm_squared(), float(jnp.finfo(op.dtype).tiny))
    real = jnp.zeros((), op.dtype).real.dtype
    problem = TvL1Problem(
        op,
        l1_op,
        y,
        op.adjoint(y),
        jnp.asarray(l1_weight, real),
        jnp.asarray(tv_weight, real),
    )
    start = jnp.zeros(op.in_shape, op.dtype) if x0 is None else jnp.asarray(x0, op.dtype)
    z1, z2 = diff.forward(start), l1_op.forward(start)
    rho = jnp.asarray(rho0, op.dtype)
    state = TvL1State(start, z1, z2, jnp.zeros_like(z1), jnp.zeros_like(z2), rho)
    final, trace = _run_kernel(
        "admm_tv_l1",
        _tv_l1_step(tv_ndim, cg_steps),
        state,
        problem,
        max_iter=max_iter,
        tol=tol,
        time_budget_s=time_budget_s,
        progress=progress,
        has_objective=True,
    )
    _report_penalty(trace, rho0, final.rho)
    return final.x, trace
