"""coded_exposure: K coded snapshots of T sub-frames each -> a (K*T, H, W) video.

Two recipes:
- GAP-TV, the published one (PnP-SCI): accelerated GAP, 40 iterations, isotropic per-frame TV
  by Chambolle with weight 0.3 on a [0, 1] data scale and 5 inner steps. GAP projects exactly
  onto the measurements, so it also fits their noise.
- PDHG on 0.5||Ax - y||^2 + w TV(x), x >= 0, for noisy captures: with `noise_sigma` given the
  weight w is the discrepancy principle's, so the result fits the data only to the noise.
`solver: auto` takes PDHG when a positive noise_sigma is given, else GAP-TV.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from api_schemas import InputProblem, JobSpec
from engine.auto import discrepancy_weight
from engine.flow import consistent_flow
from engine.operators import CodedExposure
from engine.solvers import gap_denoise, pdhg
from engine.solvers.driver import ProgressCallback, Trace
from engine.systems.common import SystemOutcome, data_scale

TV_WEIGHT = 0.3
TV_INNER_ITERATIONS = 5
GAP_ITERATIONS = 40
PDHG_ITERATIONS = 300
# Bracket for the discrepancy search on the internal [0, 1] scale.
PDHG_WEIGHT_RANGE = (1e-5, 10.0)


# prior -> (GAP denoiser, default weight on the [0, 1] scale, inner iterations, weight's origin)
_SWEPT = "from a sweep on a simulated 128x128 moving scene (scenes/), not the benchmark scenes"
GAP_PRIORS = {
    "tv": ("tv_per_frame", TV_WEIGHT, TV_INNER_ITERATIONS, "published GAP-TV weight"),
    "tv_3d": ("tv_3d", 0.3, 10, _SWEPT),
    "dct_3d": ("dct_3d", 0.08, 1, _SWEPT),
    "wavelet_3d": ("wavelet_3d", 0.15, 1, _SWEPT),
    "tv_motion": ("tv_per_frame", TV_WEIGHT, TV_INNER_ITERATIONS, "published GAP-TV weight"),
}
MOTION_ROUNDS = 2  # flow rounds of the tv_motion prior; neither it nor the weight was tuned


STATIC_TOLERANCE = 0.01  # of full scale: snapshots agreeing this well on a pixel = static
STATIC_RADIUS = 2


def static_pixels(y: jnp.ndarray, code_sum: np.ndarray, sigma: float | None):
    """Pixels whose coded values are explained by one constant over all K*T sub-frames.

    With the same mask in every snapshot, a static pixel's y_k / sum_t mask_t is the same for
    every k. Needs K >= 2: one snapshot is always explained by a constant, so nothing is called
    static then. Returns (static (H, W), value (H, W), tolerance)."""
    level = np.asarray(y) / np.where(code_sum > 0, code_sum, 1.0)[None]
    tolerance = STATIC_TOLERANCE
    if sigma:
        tolerance = max(tolerance, 3.0 * sigma / float(np.min(code_sum[code_sum > 0])))
    if y.shape[0] < 2:
        return np.zeros(code_sum.shape, bool), level[0], tolerance
    spread = level.max(axis=0) - level.min(axis=0)
    agree = (spread <= tolerance) & (code_sum > 0)
    # A moving pixel's sums can agree by chance; static regions are contiguous, so a pixel is
    # static only if its whole 5x5 neighbourhood agrees (this removed every false static pixel
    # on the simulated scene, which the bare test called static at 3.5% of the frame).
    from scipy.ndimage import binary_erosion

    static = binary_erosion(agree, np.ones((2 * STATIC_RADIUS + 1,) * 2, bool))
    return static, level.mean(axis=0), tolerance


def _gap(spec: JobSpec, op, y, progress, sigma=None) -> tuple[jnp.ndarray, Trace, dict]:
    recon = spec.recon
    prior = "tv" if recon.prior == "auto" else recon.prior
    denoiser, default_weight, inner, origin = GAP_PRIORS[prior]
    weight = default_weight if recon.weight is None else recon.weight
    extra, static_report = (), {}
    if recon.prior == "auto":
        code_sum = np.asarray(jnp.sum(op.mask, axis=0))
        static, value, tolerance = static_pixels(y, code_sum, sigma)
        fraction = float(np.mean(static))
        if y.shape[0] >= 2:
            static_reason = (
                f"auto: pixels whose y_k / sum_t mask_t agree across all {y.shape[0]} "
                f"snapshots to within {tolerance:.3g} of full scale, over a whole "
                f"{2 * STATIC_RADIUS + 1}x{2 * STATIC_RADIUS + 1} neighbourhood, are one "
                "constant over every sub-frame, fixed at it and not re-estimated per frame"
            )
        else:
            static_reason = "auto: one snapshot cannot tell static pixels apart"
        static_report = {"static_fraction": fraction, "static_reason": static_reason}
        if fraction > 0:
            denoiser = "tv_per_frame_static"
            extra = (jnp.asarray(static), jnp.asarray(value, y.dtype))
    x, trace = gap_denoise(
        op.mask,
        y,
        denoiser,
        weight,
        inner,
        max_iter=recon.max_iter or GAP_ITERATIONS,
        accelerate=True,
        tol=recon.tol,
        time_budget_s=recon.time_budget_s,
        progress=progress,
        extra=extra,
    )
    motion_report = {}
    if prior == "tv_motion":
        x, trace, motion_report = _motion_rounds(op, y, x, trace, weight, inner, recon)
    if recon.prior == "auto":
        prior_reason = (
            "auto: per-frame isotropic TV, the published GAP-TV prior (the 3-D "
            "priors scored lower on the simulated and benchmark scenes)"
        )
    else:
        prior_reason = "requested"
    if recon.solver == "gap":
        solver_reason = "requested"
    else:
        solver_reason = (
            "auto: no noise level given, so GAP, whose projection is exact "
            "because A A^T is diagonal"
        )
    if recon.weight is not None:
        weight_reason = "given by recon.weight"
    else:
        weight_reason = f"{origin}: {default_weight} on the internal [0, 1] scale"
    model = {
        "prior": denoiser,
        "prior_reason": prior_reason,
        "solver": "gap_accelerated",
        "solver_reason": solver_reason,
        "weight": float(weight),
        "weight_reason": weight_reason,
        "denoiser_inner_iterations": inner,
        **static_report,
        **motion_report,
    }
    return x, trace, model


def _motion_rounds(op, y, x, trace: Trace, weight: float, inner: int, recon):
    """GAP-TV again from x, its denoiser now TV then averaging along forward/backward-
    consistent flow between neighbouring frames (brightness constancy), MOTION_ROUNDS times."""
    rounds = []
    for _ in range(MOTION_ROUNDS):
        t0 = time.perf_counter()
        motion = jax.block_until_ready(consistent_flow(x))
        trace.solve_s += time.perf_counter() - t0  # the flow is part of the solve (its compile too)
        x, more = gap_denoise(
            op.mask,
            y,
            "tv_per_frame_motion",
            weight,
            inner,
            max_iter=recon.max_iter or GAP_ITERATIONS,
            extra=motion,
            x0=x,
        )
        trace.iterations += more.iterations
        trace.compile_s += more.compile_s
        trace.solve_s += more.solve_s
        trace.residual_history += more.residual_history
        rounds.append(
            {"trusted_flow_fraction": float((jnp.mean(motion[2]) + jnp.mean(motion[5])) / 2)}
        )
    trace.stop_reason = f"GAP-TV, then {MOTION_ROUNDS} motion-compensated GAP-TV runs"
    report = {
        "flow_rounds": rounds,
        "motion_reason": "GAP-TV, then flow between neighbouring "
        "frames (forward/backward consistent) and GAP whose denoiser also averages each "
        "frame with its neighbours along the trusted flow",
    }
    return x, trace, report


def _pdhg(spec: JobSpec, op, y, sigma: float | None, progress) -> tuple[jnp.ndarray, Trace, dict]:
    recon = spec.recon
    iterations = recon.max_iter or PDHG_ITERATIONS

    def run(weight: float, report_progress=None):
        return pdhg(
            op,
            y,
            tv_weight=weight,
            tv_ndim=2,
            nonnegative=True,
            max_iter=iterations,
            tol=recon.tol,
            time_budget_s=recon.time_budget_s,
            progress=report_progress,
        )

    model = {
        "prior": "tv_per_frame_nonnegative",
        "solver": "pdhg",
        "solver_reason": "requested"
        if recon.solver == "pdhg"
        else "auto: a noise level is given, so a solver that fits the data only to the noise",
    }
    if recon.weight is not None:
        x, trace = run(recon.weight, progress)
        model.update(weight=float(recon.weight), weight_reason="given by recon.weight")
        return x, trace, model
    if sigma is None:
        raise InputProblem(
            "solver 'pdhg' needs recon.weight or recon.noise_sigma (the noise "
            "level, for the discrepancy principle)."
        )
    traces: list[Trace] = []

    def solve_for(weight: float):
        x, trace = run(weight)
        traces.append(trace)
        if progress is not None:
            progress(min(len(traces) / 17, 0.99))
        return x

    choice = discrepancy_weight(
        solve_for,
        lambda x: float(jnp.linalg.norm(op.forward(x) - y)),
        sigma,
        int(np.prod(y.shape)),
        *PDHG_WEIGHT_RANGE,
    )
    trace = traces[-1]
    trace.iterations = sum(t.iterations for t in traces)
    trace.compile_s = sum(t.compile_s for t in traces)
    trace.solve_s = sum(t.solve_s for t in traces)
    trace.stop_reason = f"{len(traces)} PDHG solves for the discrepancy search; last: " + (
        trace.stop_reason
    )
    model.update(
        weight=choice.weight,
        weight_reason=choice.reason,
        weight_trials=[[w, r] for w, r in choice.trials],
    )
    return jnp.asarray(choice.x), trace, model


def solve(
    spec: JobSpec,
    arrays: dict[str, np.ndarray],
    dtype: np.dtype,
    progress: ProgressCallback | None = None,
) -> SystemOutcome:
    mask = arrays["mask"].astype(dtype)
    meas = arrays["measurements"].astype(dtype)
    if meas.ndim == 2:
        meas = meas[None]
    frames, height, width = mask.shape
    recon = spec.recon

    code_sum = np.sum(mask, axis=0)
    observed = code_sum > 0
    unobserved = int(np.count_nonzero(~observed))
    level = np.where(observed, meas / np.where(observed, code_sum, 1), 0)
    scale, scale_reason = data_scale(recon.data_scale, level, np.broadcast_to(observed, meas.shape))
    op = CodedExposure(jnp.asarray(mask), snapshots=meas.shape[0])
    y = jnp.asarray(meas / np.asarray(scale, dtype))

    sigma = None if recon.noise_sigma is None else recon.noise_sigma / scale
    use_pdhg = recon.solver == "pdhg" or (recon.solver == "auto" and bool(sigma))
    if use_pdhg:
        x, trace, chosen = _pdhg(spec, op, y, sigma, progress)
    else:
        x, trace, chosen = _gap(spec, op, y, progress, sigma)

    y_norm = float(jnp.linalg.norm(y))
    r_norm = float(jnp.linalg.norm(op.forward(x) - y))
    residual = r_norm / y_norm if y_norm > 0 else r_norm

    warnings = []
    if unobserved:
        warnings.append(
            f"{unobserved} of {height * width} pixels are zero in every sub-frame of the mask; "
            "they carry no data and are filled by the prior alone."
        )
    model = {
        "system": "coded_exposure",
        "snapshots": int(meas.shape[0]),
        "frames_per_snapshot": int(frames),
        "frame_shape": [int(height), int(width)],
        **chosen,
        "data_scale": scale,
        "data_scale_reason": scale_reason,
        "noise_sigma": recon.noise_sigma,
        "unobserved_pixels": unobserved,
    }
    x_out = np.asarray(x) * np.asarray(scale, dtype)
    return SystemOutcome(x=x_out, trace=trace, residual=residual, model=model, warnings=warnings)
