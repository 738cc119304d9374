"""Runs a jit-compiled iteration in chunks, so the host can report progress, honour a wall-clock
budget and a cancel, and catch NaN/Inf between chunks, while each chunk stays one compiled loop.

A kernel is `step(state, data) -> (state, residual, objective)` with `x_of(state)` giving the
iterate (objective may be NaN where a solver has none). The problem's arrays travel in `data`
as arguments, not as closed-over constants. Kernels built once per configuration (GAP-TV) ask
for `reuse=True`: their compiled loop is kept per (kernel, shapes, dtypes) for the life of the
process, so a worker compiles once per shape; JAX's persistent cache covers a new process.
The key holds the kernel functions themselves, so reuse is refused for a kernel that is not
stable (a lambda, or a closure not marked `stable_kernel` by the cached factory that builds it):
a fresh function per job would add an entry per job, forever. The cache also keeps at most
MAX_COMPILED loops, dropping the least recently used.
The driver stops on max_iter, on relative change below tol, or on the time budget; with a time
budget it returns the best iterate seen at a chunk boundary (lowest objective where there is one).
Between chunks it shows the iterate to `engine.live`'s observer and stops when a finish is asked.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from engine import live
from engine.errors import SolverDiverged

ProgressCallback = Callable[[float], None]
FINISHED_EARLY = "finished early on request (the iterate reached was kept)"


@dataclass
class Trace:
    solver: str
    iterations: int = 0
    stop_reason: str = ""
    step_size: float | None = None
    residual_history: list[float] = field(default_factory=list)
    objective_history: list[float] = field(default_factory=list)
    change_history: list[float] = field(default_factory=list)
    compile_s: float = 0.0
    solve_s: float = 0.0
    notes: dict[str, Any] = field(default_factory=dict)

    def absorb(self, other: Trace, earlier: bool = False) -> None:
        """Count another solve of the same reconstruction in this trace: its iterations, its
        times and every history, after this trace's (or before it, for a solve that ran
        first)."""
        self.iterations += other.iterations
        self.compile_s += other.compile_s
        self.solve_s += other.solve_s
        for name in ("residual_history", "objective_history", "change_history"):
            mine, theirs = getattr(self, name), getattr(other, name)
            setattr(self, name, theirs + mine if earlier else mine + theirs)


def _chunk_loop(step, x_of, chunk: int):
    def advance(state, data, n_steps, tol):
        dtype = x_of(state).real.dtype
        empty = jnp.full((chunk,), jnp.nan, dtype=dtype)

        def cond(carry):
            i, _, _, _, _, last_change, finite = carry
            return (i < n_steps) & (last_change >= tol) & finite

        def body(carry):
            i, st, rh, oh, ch, _, _ = carry
            x_old = x_of(st)
            st, res, obj = step(st, data)
            x_new = x_of(st)
            tiny = jnp.finfo(dtype).tiny
            moved = jnp.linalg.norm(x_new - x_old)
            change = moved / jnp.maximum(jnp.linalg.norm(x_old), tiny)
            # a NaN or Inf anywhere in x_new (x_old finite, or the loop had stopped) makes the
            # step's norm one: no pass of its own over x (GAP-TV about 3 % faster). Not the
            # ratio: from a zero start it is rightly huge, and may overflow
            finite = jnp.isfinite(moved) & jnp.isfinite(res)
            rh, oh, ch = rh.at[i].set(res), oh.at[i].set(obj), ch.at[i].set(change)
            return i + 1, st, rh, oh, ch, change, finite

        inf = jnp.asarray(jnp.inf, dtype=dtype)
        carry = (0, state, empty, empty, empty, inf, jnp.asarray(True))
        i, state, rh, oh, ch, _, finite = jax.lax.while_loop(cond, body, carry)
        return state, i, rh, oh, ch, finite

    return advance


MAX_COMPILED = 64  # compiled loops kept; a worker sees a few shapes per system
_COMPILED: OrderedDict[tuple, Any] = OrderedDict()


def stable_kernel(fn: Callable) -> Callable:
    """Mark a kernel closure that its factory builds once per configuration (a cached
    factory), so the compiled-loop cache may key on it."""
    fn._stable_kernel = True  # type: ignore[attr-defined]
    return fn


def is_stable_kernel(fn: Callable) -> bool:
    """A module-level function, or a closure marked by stable_kernel; never a lambda."""
    if getattr(fn, "_stable_kernel", False):
        return True
    name = getattr(fn, "__qualname__", "<lambda>")
    return "<lambda>" not in name and "<locals>" not in name


def _signature(tree: Any) -> tuple:
    leaves, treedef = jax.tree_util.tree_flatten(tree)
    return (treedef, tuple((np.shape(x), jnp.asarray(x).dtype) for x in leaves))


def _compiled_loop(step, x_of, chunk: int, state, data, tol_value, reuse: bool):
    """The compiled chunk loop for these shapes, and the seconds spent compiling it now."""
    if reuse:
        for role, fn in (("step", step), ("x_of", x_of)):
            if not is_stable_kernel(fn):
                raise ValueError(
                    f"reuse=True keys the compiled-loop cache on the kernel, but this {role} "
                    f"({getattr(fn, '__qualname__', fn)!r}) is built afresh per call: use a "
                    "module-level function, or mark the closure of a cached factory with "
                    "stable_kernel"
                )
    # x64 in the key: a loop compiled before engine.runtime enabled it takes int32 counters
    key = (step, x_of, chunk, _signature(state), _signature(data), jax.config.jax_enable_x64)
    if reuse and key in _COMPILED:
        _COMPILED.move_to_end(key)
        return _COMPILED[key], 0.0
    t0 = time.perf_counter()
    compiled = (
        jax.jit(_chunk_loop(step, x_of, chunk)).lower(state, data, chunk, tol_value).compile()
    )
    if reuse:
        _COMPILED[key] = compiled
        while len(_COMPILED) > MAX_COMPILED:
            _COMPILED.popitem(last=False)
    return compiled, time.perf_counter() - t0


def _floats(values: np.ndarray) -> list[float]:
    return [float(v) for v in values]


def run_iterations(
    name: str,
    step: Callable[[Any, Any], tuple[Any, jax.Array, jax.Array]],
    x_of: Callable[[Any], jax.Array],
    state: Any,
    data: Any,
    max_iter: int,
    tol: float | None = None,
    time_budget_s: float | None = None,
    progress: ProgressCallback | None = None,
    chunk: int = 10,
    reuse: bool = False,
    has_objective: bool = False,
) -> tuple[Any, Trace]:
    trace = Trace(solver=name)
    chunk = max(1, min(chunk, max_iter))
    tol_value = np.asarray(0.0 if tol is None else tol, dtype=x_of(state).real.dtype)
    compiled, trace.compile_s = _compiled_loop(step, x_of, chunk, state, data, tol_value, reuse)

    t0 = time.perf_counter()
    best, best_objective = state, np.inf
    while trace.iterations < max_iter:
        n = min(chunk, max_iter - trace.iterations)
        state, done, rh, oh, ch, finite = compiled(state, data, n, tol_value)
        done = int(done)
        # sliced on the host: a device slice per distinct `done` is an eager compile of its own
        trace.residual_history += _floats(np.asarray(rh)[:done])
        trace.change_history += _floats(np.asarray(ch)[:done])
        if has_objective:
            trace.objective_history += _floats(np.asarray(oh)[:done])
        trace.iterations += done
        if not bool(finite):
            raise SolverDiverged(name, trace.iterations)
        objective = trace.objective_history[-1] if has_objective and done else -np.inf
        if time_budget_s is None or not has_objective or objective <= best_objective:
            best, best_objective = state, objective
        if progress is not None:
            progress(trace.iterations / max_iter)
        live.observe(lambda st=state: np.asarray(x_of(st)), trace.residual_history)
        if live.finishing():
            trace.stop_reason = FINISHED_EARLY
            break
        if tol is not None and done < n:
            trace.stop_reason = f"relative change below tol={tol:g}"
            break
        if time_budget_s is not None and time.perf_counter() - t0 >= time_budget_s:
            trace.stop_reason = f"time budget of {time_budget_s:g} s reached (best iterate kept)"
            break
    else:
        trace.stop_reason = f"max_iter={max_iter} reached"
    jax.block_until_ready(best)
    trace.solve_s = time.perf_counter() - t0
    return best, trace
