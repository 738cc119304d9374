"""CS-MUVI video from a single-pixel camera (Sankaranarayanan, Studer & Baraniuk, ICCP 2012).

1. Previews: any N_L consecutive dual-scale measurements see the (H/b, W/b) block means
   through a row-permuted Hadamard matrix, so each frame's preview is that matrix's inverse
   (its transpose / N_L) applied to the N_L measurements centred on the frame's window: exact
   least squares, no iterations.
2. Optical flow (engine.flow) between consecutive previews, upsampled to H x W and averaged
   over 3 frames; only the forward-backward consistent part is used.
3. The video: min 0.5 ||A x - y||^2 + mu ||B x||_1 + w sum_t TV(x_t) by ADMM, B the
   brightness-constancy residual of each frame against the next along the flow; x >= 0 by
   clipping the result. Then the flow is estimated again on the recovered video and the
   problem solved again, for a few rounds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from engine.flow import consistent_flow
from engine.operators.base import Scaled, stack
from engine.operators.p2c2 import BrightnessConstancy
from engine.operators.single_pixel import DualScalePatterns
from engine.priors.base import Prior
from engine.solvers import admm, admm_tv_l1
from engine.solvers.driver import ProgressCallback, Trace


def preview_windows(op: DualScalePatterns) -> list[tuple[int, int]]:
    """(start, stop) of the N_L consecutive measurements centred on each frame's window."""
    m, n_low = op.out_shape[0], op.low.shape[1]
    out = []
    for t in range(op.frames):
        centre = (t + 0.5) * op.per_window
        start = int(np.clip(round(centre - n_low / 2), 0, m - n_low))
        out.append((start, start + n_low))
    return out


def previews(op: DualScalePatterns, y_raw: np.ndarray) -> np.ndarray:
    """(F, H/b, W/b) block means by least squares on each frame's N_L measurements. The
    window's low-resolution rows are N_L distinct Hadamard rows (orthogonal, norm^2 N_L) and
    every fine code sums to b*b/2, so the solution is L^T y / (N_L b*b/2)."""
    b, (h, w) = op.block, op.image_shape
    low = np.asarray(op.low, np.float64)
    n_low = low.shape[1]
    out = []
    for start, stop in preview_windows(op):
        means = low[start:stop].T @ np.asarray(y_raw[start:stop], np.float64)
        out.append((means / (n_low * b * b / 2)).reshape(h // b, w // b))
    return np.stack(out)


def upsample(low: np.ndarray, shape) -> np.ndarray:
    """Block means -> (F, H, W), bilinear between block centres."""
    return np.asarray(jax.image.resize(jnp.asarray(low), (low.shape[0], *shape), "linear"))


def running_mean(frames: jax.Array) -> jax.Array:
    """Each frame averaged with its two neighbours (the end frames kept)."""
    if frames.shape[0] < 3:
        return frames
    inner = (frames[:-2] + frames[1:-1] + frames[2:]) / 3.0
    return frames.at[1:-1].set(inner)


@dataclass(frozen=True)
class VideoSettings:
    """Weights on the internal [0, 1] scale with A scaled by 1/sqrt(N)."""

    tv_weight: float  # per frame, far below a still image's: the flow pools frames' data
    flow_l1_weight: float  # TV prior: weight of ||B x||_1
    flow_quadratic_weight: float  # other priors: mu of 0.5 mu ||B x||^2
    first_alpha: float  # flow smoothness on the previews
    later_alpha: float  # and on a recovered video, which holds finer detail
    rounds: int
    iterations: int
    cg_steps: int


def flow_recovery(
    op: DualScalePatterns,
    y,
    start: np.ndarray,
    settings: VideoSettings,
    prior: Prior | None = None,
    tol: float | None = None,
    time_budget_s: float | None = None,
    progress: ProgressCallback | None = None,
) -> tuple[jax.Array, Trace, dict]:
    """Rounds of (flow on the current frames, flow-coupled solve); round 1's frames are the
    upsampled previews. prior None is TV per frame, with the flow term as an L1 (a wrong flow
    vector is then violated outright instead of bending the frames to it); any other prior
    gets the quadratic flow term under A. Returns the video (clipped at 0), the last solve's
    trace and a report block. ADMM, not PDHG: the coupling is a chain over all F frames, and
    PDHG's gradient steps spread a frame's data to the far frames far too slowly (on a still
    scene PDHG stalled at 21 dB where ADMM's CG x-steps reached 35 dB)."""
    x = jnp.asarray(start, op.dtype)
    y = jnp.asarray(y, op.dtype)
    per_round = []
    trace = None
    budget_left = time_budget_s
    started = time.perf_counter()
    compile_s, iterations = 0.0, 0
    for r in range(settings.rounds):
        # each preview's leakage from the fine codes is independent from frame to frame and
        # reads as motion, so round 1 takes its flow from a 3-frame running mean of them
        alpha = settings.later_alpha if r else settings.first_alpha
        u, v, ok, *_ = consistent_flow(x if r else running_mean(x), alpha)
        coupling = BrightnessConstancy(op.in_shape, u, v, ok)
        common = {
            "max_iter": settings.iterations,
            "tol": tol,
            "time_budget_s": None if budget_left is None else budget_left / (settings.rounds - r),
            "progress": progress,
            "cg_steps": settings.cg_steps,
            "x0": x,
        }
        if prior is None:
            x, trace = admm_tv_l1(
                op, y, coupling, settings.flow_l1_weight, settings.tv_weight, **common
            )
        else:
            weight = float(np.sqrt(settings.flow_quadratic_weight))
            coupled = stack([op, Scaled(coupling, weight)])
            zeros = jnp.zeros((op.frames - 1) * op.n, op.dtype)
            x, trace = admm(coupled, jnp.concatenate([y, zeros]), prior, **common)
        x = jnp.maximum(x, 0.0)
        compile_s, iterations = compile_s + trace.compile_s, iterations + trace.iterations
        if budget_left is not None:
            budget_left = max(budget_left - trace.solve_s - trace.compile_s, 0.0)
        per_round.append(
            {
                "flow_alpha": alpha,
                "trusted_flow_fraction": float(jnp.mean(ok)),
                "mean_flow_px": float(jnp.mean(jnp.hypot(u, v))),
                "iterations": trace.iterations,
                "stop_reason": trace.stop_reason,
            }
        )
    # the trace stands for all rounds: their iterations, and flow estimation counted as solve
    trace.iterations, trace.compile_s = iterations, compile_s
    trace.solve_s = time.perf_counter() - started - compile_s
    report = {
        "method": "CS-MUVI: least-squares previews, optical flow, flow-coupled recovery (ADMM)",
        "coupling": "L1 of the flow residual"
        if prior is None
        else "quadratic flow residual under the data term",
        "tv_weight": settings.tv_weight if prior is None else None,
        "flow_weight": settings.flow_l1_weight if prior is None else settings.flow_quadratic_weight,
        "cg_steps": settings.cg_steps,
        "rounds": per_round,
    }
    return x, trace, report
