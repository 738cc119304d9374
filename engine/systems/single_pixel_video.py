"""CS-MUVI video from a single-pixel camera (Sankaranarayanan, Studer & Baraniuk, ICCP 2012).

1. Previews: any N_L consecutive dual-scale measurements see the (H/b, W/b) block means
   through a row-permuted Hadamard matrix, so each frame's preview is that matrix's inverse
   (its transpose / N_L) applied to the N_L measurements centred on the frame's window: exact
   least squares, no iterations.
2. Optical flow (engine.flow) between consecutive previews, upsampled to H x W; only the
   forward-backward consistent part is used.
3. The video: min 0.5 ||A x - y||^2 + 0.5 mu ||B x||^2 + w sum_t TV(x_t) by ADMM, the flow
   term stacked under A, B the brightness-constancy residual of each frame against the next
   along the flow; x >= 0 by clipping the result. With more rounds the flow is estimated again
   on the recovered video and the problem solved again.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from engine.flow import consistent_flow
from engine.operators.base import Scaled, stack
from engine.operators.p2c2 import BrightnessConstancy
from engine.operators.single_pixel import DualScalePatterns
from engine.priors.base import Prior
from engine.solvers import admm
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


def flow_recovery(
    op: DualScalePatterns,
    y,
    start: np.ndarray,
    prior: Prior,
    flow_weight: float,
    flow_alpha: float,
    rounds: int,
    iterations: int,
    cg_steps: int,
    tol: float | None = None,
    time_budget_s: float | None = None,
    progress: ProgressCallback | None = None,
) -> tuple[jax.Array, Trace, dict]:
    """Rounds of (flow on the current frames, flow-coupled solve); round 1's frames are the
    upsampled previews. Returns the video (clipped at 0), the last solve's trace and a report
    block. ADMM, not PDHG: the coupling is a chain over all F frames, and PDHG's gradient
    steps spread a frame's data to the far frames far too slowly (on a still scene PDHG stalled
    at 21 dB where ADMM's CG x-steps reached 35 dB), while CG solves the coupled quadratic."""
    x = jnp.asarray(start, op.dtype)
    y = jnp.asarray(y, op.dtype)
    zeros = jnp.zeros((op.frames - 1) * op.n, op.dtype)
    per_round = []
    trace = None
    for _ in range(rounds):
        u, v, ok, *_ = consistent_flow(x, flow_alpha)
        coupling = BrightnessConstancy(op.in_shape, u, v, ok)
        coupled = stack([op, Scaled(coupling, float(np.sqrt(flow_weight)))])
        x, trace = admm(
            coupled,
            jnp.concatenate([y, zeros]),
            prior,
            max_iter=iterations,
            tol=tol,
            time_budget_s=time_budget_s,
            progress=progress,
            cg_steps=cg_steps,
            x0=x,
        )
        x = jnp.maximum(x, 0.0)
        per_round.append(
            {
                "trusted_flow_fraction": float(jnp.mean(ok)),
                "mean_flow_px": float(jnp.mean(jnp.hypot(u, v))),
                "iterations": trace.iterations,
            }
        )
    report = {
        "method": "CS-MUVI: least-squares previews, optical flow, flow-coupled recovery (ADMM)",
        "flow_weight": flow_weight,
        "flow_alpha": flow_alpha,
        "cg_steps": cg_steps,
        "rounds": per_round,
    }
    return x, trace, report
