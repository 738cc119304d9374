"""Runs a jit-compiled iteration in chunks, so the host can report progress, honour a wall-clock
budget and a cancel, and catch NaN/Inf between chunks, while each chunk stays one compiled loop.

A kernel is `step(state, data) -> (state, residual_norm)` with `x_of(state)` giving the
iterate. The problem's arrays travel in `data` as arguments, never as closed-over constants, so
one compiled loop serves every job of the same shapes: compiled loops are kept per (kernel,
shapes, dtypes) for the life of the process, and JAX's persistent cache covers a new process.
The driver stops on max_iter, on relative change below tol, or on the time budget.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from engine.errors import SolverDiverged

ProgressCallback = Callable[[float], None]


@dataclass
class Trace:
    solver: str
    iterations: int = 0
    stop_reason: str = ""
    step_size: float | None = None
    residual_history: list[float] = field(default_factory=list)
    change_history: list[float] = field(default_factory=list)
    compile_s: float = 0.0
    solve_s: float = 0.0


def _chunk_loop(step, x_of, chunk: int):
    def advance(state, data, n_steps, tol):
        res_hist = jnp.full((chunk,), jnp.nan, dtype=x_of(state).real.dtype)
        chg_hist = jnp.full((chunk,), jnp.nan, dtype=x_of(state).real.dtype)

        def cond(carry):
            i, _, _, _, last_change, finite = carry
            return (i < n_steps) & (last_change >= tol) & finite

        def body(carry):
            i, st, rh, ch, _, _ = carry
            x_old = x_of(st)
            st, res = step(st, data)
            x_new = x_of(st)
            tiny = jnp.finfo(x_new.real.dtype).tiny
            change = jnp.linalg.norm(x_new - x_old) / jnp.maximum(jnp.linalg.norm(x_old), tiny)
            finite = jnp.all(jnp.isfinite(x_new)) & jnp.isfinite(res)
            return i + 1, st, rh.at[i].set(res), ch.at[i].set(change), change, finite

        inf = jnp.asarray(jnp.inf, dtype=res_hist.dtype)
        carry = (0, state, res_hist, chg_hist, inf, jnp.asarray(True))
        i, state, res_hist, chg_hist, _, finite = jax.lax.while_loop(cond, body, carry)
        return state, i, res_hist, chg_hist, finite

    return advance


_COMPILED: dict[tuple, Any] = {}


def _signature(tree: Any) -> tuple:
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    return (treedef, tuple((np.shape(x), jnp.asarray(x).dtype) for x in leaves))


def _compiled_loop(step, x_of, chunk: int, state, data, tol_value) -> tuple[Any, float]:
    """The compiled chunk loop for these shapes, and the seconds spent compiling it now."""
    key = (step, x_of, chunk, _signature(state), _signature(data))
    if key in _COMPILED:
        return _COMPILED[key], 0.0
    t0 = time.perf_counter()
    advance = jax.jit(_chunk_loop(step, x_of, chunk))
    compiled = advance.lower(state, data, chunk, tol_value).compile()
    _COMPILED[key] = compiled
    return compiled, time.perf_counter() - t0


def run_iterations(
    name: str,
    step: Callable[[Any, Any], tuple[Any, jax.Array]],
    x_of: Callable[[Any], jax.Array],
    state: Any,
    data: Any,
    max_iter: int,
    tol: float | None = None,
    time_budget_s: float | None = None,
    progress: ProgressCallback | None = None,
    chunk: int = 10,
) -> tuple[Any, Trace]:
    trace = Trace(solver=name)
    chunk = max(1, min(chunk, max_iter))
    tol_value = np.asarray(0.0 if tol is None else tol, dtype=x_of(state).real.dtype)
    compiled, trace.compile_s = _compiled_loop(step, x_of, chunk, state, data, tol_value)

    t0 = time.perf_counter()
    best = state
    while trace.iterations < max_iter:
        n = min(chunk, max_iter - trace.iterations)
        new_state, done, res_hist, chg_hist, finite = compiled(state, data, n, tol_value)
        done = int(done)
        trace.residual_history += [float(v) for v in np.asarray(res_hist[:done])]
        trace.change_history += [float(v) for v in np.asarray(chg_hist[:done])]
        trace.iterations += done
        if not bool(finite):
            raise SolverDiverged(name, trace.iterations)
        state = best = new_state
        if progress is not None:
            progress(trace.iterations / max_iter)
        if tol is not None and done < n:
            trace.stop_reason = f"relative change below tol={tol:g}"
            break
        elapsed = time.perf_counter() - t0
        if time_budget_s is not None and elapsed >= time_budget_s:
            trace.stop_reason = f"time budget of {time_budget_s:g} s reached"
            break
    else:
        trace.stop_reason = f"max_iter={max_iter} reached"
    jax.block_until_ready(best)
    trace.solve_s = time.perf_counter() - t0
    return best, trace
