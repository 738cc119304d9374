"""GAP with the non-local low-rank denoiser (DeSCI's prior), in rounds.

Each round matches blocks on the current iterate, then runs accelerated GAP iterations whose
denoiser shrinks those groups at a noise level falling geometrically from round to round. The
rounds are planned from the time the first one took, so a time budget shortens the schedule
(a faster descent of the noise level) instead of cutting it off halfway.
"""

from __future__ import annotations

import functools
import math
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from engine import live
from engine.priors.nonlocal_lowrank import (
    NonlocalConfig,
    basis_shape,
    block_match,
    coverage,
    shrink_groups,
)
from engine.solvers.common import reference_norm, x_of
from engine.solvers.driver import (
    FINISHED_EARLY,
    ProgressCallback,
    Trace,
    run_iterations,
    stable_kernel,
)
from engine.solvers.gap import (
    block_frames,
    data_terms,
    gap_push,
    projection_gram,
    warm_accumulator,
)

DEFAULT_CONFIG = NonlocalConfig()


def _blocks(x: jax.Array, frames: int) -> jax.Array:
    return x.reshape(-1, frames, *x.shape[-2:])


@functools.partial(jax.jit, static_argnames=("frames", "config"))
def match_groups(x: jax.Array, frames: int, config: NonlocalConfig):
    """Groups and coverage counts for every snapshot's (T, H, W) block, one block at a time."""

    def one(block):
        groups = block_match(block, config)
        return groups, coverage(block, groups, config.patch)

    return jax.lax.map(one, _blocks(x, frames))


_MATCHERS: dict[tuple, object] = {}


def _compiled_matcher(x: jax.Array, frames: int, config: NonlocalConfig):
    """match_groups compiled for this shape, and the seconds spent compiling it now (so the
    solve time counts the matching itself, not its compilation)."""
    key = (x.shape, x.dtype, frames, config)
    if key in _MATCHERS:
        return _MATCHERS[key], 0.0
    t0 = time.perf_counter()
    _MATCHERS[key] = match_groups.lower(x, frames, config).compile()
    return _MATCHERS[key], time.perf_counter() - t0


class NonlocalState(NamedTuple):
    x: jax.Array
    y1: jax.Array  # accelerated GAP's running sum of residuals
    k: jax.Array  # the iteration within the round: which noise level of the schedule
    basis: jax.Array  # every group's singular vectors, as last computed (config.eigen_every)


@functools.cache
def _step(config: NonlocalConfig, pinned: bool, noisy: bool):
    @stable_kernel
    def step(state: NonlocalState, data):
        x, y1, k = state.x, state.y1, state.k
        op, y, gram, sigmas, y_norm, groups, counts, terms, static, value, noise2 = data
        yb = op.forward(x)
        sigma = sigmas[jnp.minimum(k, sigmas.shape[0] - 1)]
        if noisy:
            # Noisy data are not projected onto exactly: the MAP step between the data (noise
            # variance noise2) and the denoiser's estimate (its level sigma) is
            # x + A^T (y - A x) / (A A^T + noise2 / sigma^2), so the data weigh less as the
            # prior grows sure; no accumulation (that is what fits the noise).
            residual, y1, push = gap_push(y, yb, y1, terms, accelerate=False)
            x = x + op.adjoint(push / (gram + noise2 / sigma**2))
        else:
            residual, y1, push = gap_push(y, yb, y1, terms, accelerate=True)
            x = x + op.adjoint(push / gram)
        if pinned:  # static pixels: see gap._denoise, tv_per_frame_static
            x = jnp.where(static, value, x)
        blocks = (_blocks(x, block_frames(op)), groups, counts, state.basis)

        def fresh(blocks):
            return jax.lax.map(lambda a: shrink_groups(*a[:3], sigma, config), blocks)

        def kept(blocks):
            return jax.lax.map(lambda a: shrink_groups(*a[:3], sigma, config, a[3]), blocks)

        if config.eigen_every == 1:  # every pass decomposes: no vectors are carried
            x, basis = fresh(blocks)[0], state.basis
        else:  # a round's first iteration has new groups, so k = 0 always decomposes
            x, basis = jax.lax.cond(k % config.eigen_every == 0, fresh, kept, blocks)
        x = x.reshape(state.x.shape)
        if pinned:
            x = jnp.where(static, value, x)
        return NonlocalState(x, y1, k + 1, basis), jnp.linalg.norm(residual) / y_norm, jnp.nan

    return step


def gap_nonlocal_lowrank(
    op,
    y: jax.Array,
    x0: jax.Array,
    sigma_start: float,
    sigma_end: float,
    rounds: int,
    iterations_per_round: int,
    config: NonlocalConfig = DEFAULT_CONFIG,
    time_budget_s: float | None = None,
    progress: ProgressCallback | None = None,
    static: tuple | None = None,
    terms=None,
    noise_sigma: float | None = None,
) -> tuple[jax.Array, Trace]:
    """Accelerated GAP from x0 (a GAP-TV result) with group low-rank shrinkage; the noise
    level runs geometrically from sigma_start to sigma_end over all iterations (internal
    [0, 1] scale). static = (mask (H, W), value (H, W)) pins pixels known to be constant."""
    gram = projection_gram(op)
    terms = data_terms(terms, y)  # as gap_denoise: linear, clipped or left out
    y_norm = reference_norm(y * (terms != 0))
    frames = block_frames(op)
    pinned = static is not None
    if static is None:
        static = (jnp.zeros(y.shape[-2:], bool), jnp.zeros(y.shape[-2:], y.dtype))
    step = _step(config, pinned, bool(noise_sigma))
    noise2 = jnp.asarray((noise_sigma or 0.0) ** 2, y.dtype)

    trace = Trace(solver="gap_accelerated_nonlocal_lowrank")
    x = jnp.asarray(x0, y.dtype)
    y1 = warm_accumulator(op, x, terms)  # x0 is a GAP-TV result, not A^T y
    planned, done, level = rounds, 0, float(sigma_start)
    t_start = time.perf_counter()
    while done < planned:
        left = planned - done
        # this round's levels: the geometric schedule from the current level to sigma_end
        ratio = (sigma_end / level) ** (1.0 / max(left * iterations_per_round - 1, 1))
        sigmas = level * ratio ** np.arange(iterations_per_round)
        matcher, compile_s = _compiled_matcher(x, frames, config)
        t0 = time.perf_counter()
        groups, counts = jax.block_until_ready(matcher(x))
        match_s = time.perf_counter() - t0
        data = (
            op,
            y,
            gram,
            jnp.asarray(sigmas, y.dtype),
            y_norm,
            groups,
            counts,
            terms,
            *static,
            noise2,
        )
        final, part = run_iterations(
            trace.solver,
            step,
            x_of,
            NonlocalState(x, y1, jnp.asarray(0), jnp.zeros(basis_shape(groups, config), y.dtype)),
            data,
            max_iter=iterations_per_round,
            chunk=iterations_per_round,
            reuse=True,
        )
        x, y1 = final.x, final.y1
        done += 1
        level = float(sigmas[-1] * ratio) if left > 1 else float(sigmas[-1])
        trace.absorb(part)
        trace.compile_s += compile_s  # the matcher's, beside the rounds'
        trace.solve_s += match_s
        if progress is not None:
            progress(done / planned)
        per_round = max(match_s + part.solve_s, 1e-9)  # compilation excluded
        trace.notes["seconds_per_round"] = per_round
        if live.finishing():
            break
        if time_budget_s is not None:
            # plan from the last round's time
            spent = time.perf_counter() - t_start
            fit = done + math.floor(max(time_budget_s - spent, 0.0) / per_round)
            if fit < rounds:
                trace.notes["rounds_cut_for_budget"] = True
            planned = min(rounds, fit)
    trace.stop_reason = (
        f"{done} rounds of {iterations_per_round} GAP iterations, noise level "
        f"{sigma_start:.4g} -> {level:.4g}"
        + (
            f" (schedule shortened to fit the {time_budget_s:g} s budget)"
            if trace.notes.get("rounds_cut_for_budget")
            else ""
        )
        + (f"; {FINISHED_EARLY}" if live.finished_early() else "")
    )
    trace.step_size = 1.0
    trace.notes.update(
        denoiser="nonlocal_lowrank",
        rounds=done,
        sigma_start=float(sigma_start),
        sigma_end=level,
        **config._asdict(),
    )
    return x, trace
