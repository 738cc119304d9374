"""coded_exposure: K coded snapshots of T sub-frames each -> a (K*T, H, W) video.

Two recipes:
- GAP-TV, the published one (PnP-SCI): accelerated GAP, 40 iterations, isotropic per-frame TV
  by Chambolle with weight 0.3 on a [0, 1] data scale and 5 inner steps. GAP projects exactly
  onto the measurements, so it also fits their noise.
- PDHG on 0.5||Ax - y||^2 + w TV(x), x >= 0, for noisy captures: with `noise_sigma` given the
  weight w is the discrepancy principle's, so the result fits the data only to the noise.
- Quality mode (`prior: nonlocal_lowrank`, and `auto` unless the time budget is too short):
  GAP-TV or GAP with 3-D TV, whichever predicts held-out measurements better
  (coded_exposure_start), then GAP rounds whose denoiser is DeSCI's non-local low-rank prior
  (block matching and weighted singular-value shrinkage of patch groups) at a falling noise
  level. Under `prior: auto`, one snapshot whose first pass shows motion is also tried as one
  image panning at one velocity (coded_exposure_panning), kept where it predicts the held-out
  measurements better than the start and than the quality mode.
`solver: auto` takes PDHG when a positive noise_sigma is given, else GAP.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from api_schemas import InputProblem, JobSpec
from engine.auto import discrepancy_weight
from engine.auto.holdout import HeldOut
from engine.flow import consistent_flow
from engine.mask_drift import resolve_mask_offset
from engine.measurement_validity import data_terms_of, excluded_warnings
from engine.noise_estimate import estimate_coded_noise
from engine.operators import CodedExposure, Diagonal
from engine.solvers import gap_denoise, pdhg
from engine.solvers.common import operator_misfit
from engine.solvers.driver import ProgressCallback, Trace
from engine.solvers.gap_nonlocal import gap_nonlocal_lowrank
from engine.systems import coded_exposure_panning as panning
from engine.systems.coded_exposure_colour import Prepared, solve_colour
from engine.systems.coded_exposure_quality import choose_plan, remember_round
from engine.systems.coded_exposure_start import Start, central_window, choose_start, fit_start
from engine.systems.coded_exposure_still import hold_still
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
    # GAP-TV first; the non-local rounds follow (_nonlocal_rounds)
    "nonlocal_lowrank": ("tv_per_frame", TV_WEIGHT, TV_INNER_ITERATIONS, "published GAP-TV weight"),
}
# the third start's weight (spatial TV plus TIME_RATIO times the L1 of the changes in time):
# from 0.1 and 0.3 on zoo seed 100 (0.1: +2 to +8 dB over 3-D TV on still scenes and crossing
# objects, 0.3 closer to 3-D TV everywhere); checked on seeds 11 and 23 and the recorded crops
TIME_TV_WEIGHT = 0.1
MOTION_ROUNDS = 2  # flow rounds of the tv_motion prior; neither it nor the weight was tuned

GAP_TV_SHARE = 0.05  # of the quality mode's progress


STATIC_TOLERANCE = 0.01  # of full scale: snapshots agreeing this well on a pixel = static
STATIC_RADIUS = 2


def static_pixels(y: jnp.ndarray, code_sum: np.ndarray, sigma: float | None, data_terms=None):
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
    if data_terms is not None:  # a clipped or bad measurement says nothing about constancy
        agree &= (np.asarray(data_terms) == 1).all(axis=0)
    # A moving pixel's sums can agree by chance; static regions are contiguous, so a pixel is
    # static only if its whole 5x5 neighbourhood agrees (this removed every false static pixel
    # on the simulated scene, which the bare test called static at 3.5% of the frame).
    from scipy.ndimage import binary_erosion

    static = binary_erosion(agree, np.ones((2 * STATIC_RADIUS + 1,) * 2, bool))
    return static, level.mean(axis=0), tolerance


def _stage(progress, start: float, end: float):
    """Progress of one stage mapped onto [start, end] of the whole job's."""
    if progress is None:
        return None
    return lambda fraction: progress(start + (end - start) * fraction)


def _gap(
    spec: JobSpec, op, y, progress, sigma=None, data_terms=None
) -> tuple[jnp.ndarray, Trace, dict]:
    recon = spec.recon
    prior = "tv" if recon.prior == "auto" else recon.prior
    quality = recon.prior in ("auto", "nonlocal_lowrank") and recon.quality != "fast"
    denoiser, default_weight, inner, origin = GAP_PRIORS[prior]
    weight = default_weight if recon.weight is None else recon.weight
    extra, static_report = (), {}
    if recon.prior == "auto":
        code_sum = np.asarray(jnp.sum(op.mask, axis=0))
        static, value, tolerance = static_pixels(y, code_sum, sigma, data_terms)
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
        op,
        y,
        denoiser,
        weight,
        inner,
        max_iter=recon.max_iter or GAP_ITERATIONS,
        accelerate=True,
        tol=recon.tol,
        time_budget_s=recon.time_budget_s,
        progress=_stage(progress, 0.0, GAP_TV_SHARE) if quality else progress,
        extra=extra,
        terms=data_terms,
    )
    motion_report = {}
    if prior == "tv_motion":
        x, trace, motion_report = _motion_rounds(op, y, x, trace, weight, inner, recon, data_terms)
    quality_report: dict = {}
    if recon.quality == "fast":
        quality_report = {
            "auto_reason": "recon.quality fast: GAP-TV alone",
            "quality_mode": False,
            "quality": "fast",
        }
    elif quality:
        static = extra if denoiser == "tv_per_frame_static" else None
        tv_3d, weight_3d, inner_3d, _ = GAP_PRIORS["tv_3d"]
        starts = {
            "tv": Start(denoiser, weight, inner),
            "tv_3d": Start(
                tv_3d if static is None else "tv_3d_static",
                weight_3d if recon.weight is None else recon.weight,
                inner_3d,
            ),
            "tv_3d_time": Start(
                "tv_3d_time" if static is None else "tv_3d_time_static",
                TIME_TV_WEIGHT if recon.weight is None else recon.weight,
                inner_3d,
            ),
        }
        x, trace, quality_report = _nonlocal_rounds(
            op,
            y,
            x,
            trace,
            recon,
            static,
            starts,
            _stage(progress, GAP_TV_SHARE, 1.0),
            data_terms,
            sigma,
        )
    if recon.prior == "auto":
        prior_reason = quality_report.pop("auto_reason")
    else:
        prior_reason = "requested"
        quality_report.pop("auto_reason", None)
    if recon.solver == "gap":
        solver_reason = "requested"
    elif sigma and quality:
        solver_reason = (
            "auto: a noise level is known and the quality mode asked for: GAP whose non-local "
            "rounds weigh the data against the denoiser's level (x + A^T r / (A A^T + "
            "sigma^2 / level^2)) instead of projecting onto the noisy data exactly"
        )
    elif sigma:
        solver_reason = "auto: recon.quality fast is GAP-TV, which fits the noise too"
    else:
        solver_reason = (
            "auto: no noise level given, so GAP, whose projection is exact "
            "because A A^T is diagonal"
        )
    if recon.weight is not None:
        weight_reason = "given by recon.weight"
    else:
        weight_reason = f"{origin}: {default_weight} on the internal [0, 1] scale"
    pan = quality_report.get("global_translation", {})
    if pan.get("used") and "replaced_snapshots" not in pan:
        prior = f"one image moving at a constant velocity, {panning_penalty(pan)} on it"
    elif quality_report.get("quality_mode"):
        prior = f"gap_{quality_report['start']}+nonlocal_lowrank"
        if pan.get("used"):
            prior += f"; snapshots {pan['replaced_snapshots']} one panning image each"
    else:
        prior = denoiser
    model = {
        "prior": prior,
        "prior_reason": prior_reason,
        "solver": "gap_accelerated",
        "solver_reason": solver_reason,
        "weight": float(weight),
        "weight_reason": weight_reason,
        "denoiser_inner_iterations": inner,
        **static_report,
        **motion_report,
        **quality_report,
    }
    return x, trace, model


def _motion_rounds(op, y, x, trace: Trace, weight: float, inner: int, recon, data_terms=None):
    """GAP-TV again from x, its denoiser now TV then averaging along forward/backward-
    consistent flow between neighbouring frames (brightness constancy), MOTION_ROUNDS times."""
    rounds = []
    for _ in range(MOTION_ROUNDS):
        t0 = time.perf_counter()
        motion = jax.block_until_ready(consistent_flow(x))
        trace.solve_s += time.perf_counter() - t0  # the flow is part of the solve (its compile too)
        x, more = gap_denoise(
            op,
            y,
            "tv_per_frame_motion",
            weight,
            inner,
            max_iter=recon.max_iter or GAP_ITERATIONS,
            extra=motion,
            x0=x,
            terms=data_terms,
        )
        trace.absorb(more)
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


def panning_penalty(pan: dict) -> str:
    return "TV" if pan["final_penalty"] == "tv" else "a quadratic smoothness penalty"


def _snapshot_split(split: HeldOut, k: int) -> HeldOut:
    """The start choice's held-out tenth restricted to snapshot k (its measurements (1, h, w))."""
    part = slice(k, k + 1)
    return HeldOut(split.held[part], split.fit_terms[part], split.weights[part])


def _panning(op, y, window, choice, x, plan, recon, static, data_terms, noise_sigma, trace):
    """coded_exposure_panning's candidate on each snapshot alone (one image panning at its own
    velocity), on the start choice's window and split, judged against the chosen start and
    then against the quality mode's own hold-out fit (its non-local rounds from that start, on
    the kept measurements); a report per snapshot."""
    snapshots = y.shape[0]
    if recon.prior != "auto" or recon.weight is not None:
        return [panning.not_tried("recon.prior or recon.weight given: they are GAP's")]
    if recon.time_budget_s is not None:
        return [panning.not_tried("a time budget: the quality mode's plan spends it")]
    t0 = time.perf_counter()
    search = Trace(solver="panning_search")  # its fits' times, not their histories
    window_mask, window_y = op.mask[(slice(None), *window)], y[(slice(None), *window)]
    frames = op.mask.shape[0]
    first = x[(slice(None), *window)]
    # the snapshot of each held-out measurement, in the order of the start's squared errors
    of_snapshot = np.nonzero(choice.split.held)[0]
    pans, parts = [], []
    for k in range(snapshots):
        part, squared = _snapshot_split(choice.split, k), choice.squared[of_snapshot == k]
        here = window_y[k : k + 1]
        pan = panning.candidate(
            window_mask, here, part, first[k * frames : (k + 1) * frames], squared, search
        )
        pans.append(panning.against_start(pan, squared, here, part, choice.chosen))
        parts.append(part)
    if any(pan["used"] for pan in pans):
        window_op = CodedExposure(window_mask, snapshots=snapshots)
        refined, _ = gap_nonlocal_lowrank(
            window_op,
            window_y,
            choice.video,
            plan.sigma_start,
            plan.sigma_end,
            rounds=plan.rounds,
            iterations_per_round=plan.iterations_per_round,
            config=plan.config,
            terms=choice.split.fit_terms,
            noise_sigma=noise_sigma,
            static=None if static is None else tuple(a[window] for a in static),
        )
        predicted = window_op.forward(refined)
        for k, pan in enumerate(pans):
            if pan["used"]:
                here = (predicted[k : k + 1], window_y[k : k + 1], parts[k])
                pans[k] = panning.against_quality(pan, *here)
    for pan in pans:
        pan.pop("squared", None)
    trace.compile_s += search.compile_s
    trace.solve_s += time.perf_counter() - t0 - search.compile_s
    return pans


def _replace_panning_snapshots(op, y, x, trace: Trace, pans: list[dict], data_terms):
    """The quality mode's video with each snapshot whose pan won both verdicts replaced by its
    panning image fitted to every linear measurement of that snapshot."""
    frames = op.mask.shape[0]
    for k, pan in enumerate(pans):
        if not pan["used"]:
            continue
        t0 = time.perf_counter()
        terms = None if data_terms is None else data_terms[k : k + 1]
        video, fit_trace = panning.reconstruct(op.mask, y[k : k + 1], pan, terms)
        x = x.at[k * frames : (k + 1) * frames].set(video.astype(x.dtype))
        trace.solve_s += time.perf_counter() - t0 - fit_trace.compile_s
        trace.compile_s += fit_trace.compile_s
    replaced = [k for k, pan in enumerate(pans) if pan["used"]]
    trace.stop_reason += f"; snapshots {replaced} one image panning at one velocity each (FISTA)"
    return x, trace


def _nonlocal_rounds(
    op, y, x, trace: Trace, recon, static, starts, progress, data_terms=None, noise_sigma=None
):
    """After GAP-TV: GAP rounds with the non-local low-rank denoiser, on the schedule
    recon.quality names (coded_exposure_quality); `auto` plans it from the time budget, and
    runs none when the budget leaves less than one round (GAP-TV's result is then the
    fast mode's). The rounds start from the better of `starts` by hold-out
    (coded_exposure_start); x is the first start's result."""
    budget = recon.time_budget_s
    left = None if budget is None else budget - trace.solve_s
    shape = (tuple(op.mask.shape), tuple(y.shape))
    # prior nonlocal_lowrank asked for by name always runs its rounds: balanced's, as before
    # recon.quality existed, shortened but never skipped for a budget
    quality = "balanced" if recon.quality == "auto" and recon.prior != "auto" else recon.quality
    plan, reason = choose_plan(quality, left, trace.solve_s, shape)
    if plan is None:
        return x, trace, {"auto_reason": reason, "quality_mode": False, "quality": "fast"}
    max_iter = recon.max_iter or GAP_ITERATIONS
    window = central_window(y.shape)
    window_mask, window_y = op.mask[(slice(None), *window)], y[(slice(None), *window)]
    choice = choose_start(
        CodedExposure(window_mask, snapshots=y.shape[0]),
        window_y,
        starts,
        max_iter,
        None if data_terms is None else data_terms[(slice(None), *window)],
        () if static is None else tuple(a[window] for a in static),
        challengers=("tv_3d_time",),
    )
    chosen, start_report = choice.chosen, choice.report
    trace.solve_s += choice.seconds
    pans = _panning(op, y, window, choice, x, plan, recon, static, data_terms, noise_sigma, trace)
    pan = start_report["global_translation"] = panning.panning_report(pans)
    if pan["used"] and len(pans) == 1:
        t0 = time.perf_counter()
        video, fit_trace = panning.reconstruct(op.mask, y, pan, data_terms)
        fit_trace.solve_s = time.perf_counter() - t0 + trace.solve_s
        fit_trace.compile_s += trace.compile_s
        fit_trace.stop_reason = (
            f"one image panning at {pan['velocity_px']} px a sub-frame, "
            f"{panning_penalty(pan)} on it, FISTA, {fit_trace.iterations} iterations"
        )
        reason = "auto: one image panning at one velocity replaced the quality mode"
        return video, fit_trace, {
            "auto_reason": f"{reason} (global_translation)",
            "quality_mode": False,
            "quality": plan.level,
            **start_report,
        }  # fmt: skip
    if chosen != next(iter(starts)):  # x is the first start's: the other is run in full
        x, restarted = fit_start(
            op,
            y,
            starts[chosen],
            max_iter,
            data_terms,
            static or (),
            tol=recon.tol,
            time_budget_s=None if budget is None else max(budget - trace.solve_s, 0.0),
        )
        restarted.solve_s += trace.solve_s
        restarted.compile_s += trace.compile_s
        trace = restarted
    left = None if budget is None else budget - trace.solve_s
    gap_tv_trace = trace
    x, trace = gap_nonlocal_lowrank(
        op,
        y,
        x,
        plan.sigma_start,
        plan.sigma_end,
        rounds=plan.rounds,
        iterations_per_round=plan.iterations_per_round,
        config=plan.config,
        time_budget_s=left,
        progress=progress,
        static=static,
        terms=data_terms,
        noise_sigma=noise_sigma,
    )
    remember_round(plan.level, shape, trace.notes["seconds_per_round"])
    trace.absorb(gap_tv_trace, earlier=True)
    first = {
        "tv": "GAP-TV",
        "tv_3d": "GAP with 3-D TV",
        "tv_3d_time": "GAP with spatial TV and sparse changes in time",
    }[chosen]
    trace.stop_reason = f"{first} ({gap_tv_trace.stop_reason}), then {trace.stop_reason}"
    if pan["used"]:  # several snapshots, some of them panning images
        x, trace = _replace_panning_snapshots(op, y, x, trace, pans, data_terms)
    budget_note = "" if budget is None else f", within the {budget:g} s budget"
    return (
        x,
        trace,
        {
            "auto_reason": (
                f"{reason}: {first} then DeSCI's non-local low-rank prior{budget_note}"
            ),
            "quality_mode": True,
            "quality": plan.level,
            **start_report,
            "nonlocal": {
                "rounds": trace.notes["rounds"],
                "iterations_per_round": plan.iterations_per_round,
                "sigma_start": trace.notes["sigma_start"],
                "sigma_end": trace.notes["sigma_end"],
                "schedule_shortened_for_budget": bool(trace.notes.get("rounds_cut_for_budget")),
                **plan.config._asdict(),
            },
        },
    )


def _not_tested(spec: JobSpec, use_pdhg: bool, y) -> str | None:
    """Why one snapshot's still test does not apply here (None: it does)."""
    if y.shape[0] > 1:
        return "more than one snapshot: static pixels are read where the snapshots agree"
    if spec.recon.prior != "auto":
        return f"recon.prior {spec.recon.prior!r} was asked for by name"
    if use_pdhg:
        return "recon.solver pdhg was asked for"
    return None


def _still_scene(spec: JobSpec, use_pdhg: bool, y, mask, terms, sigma: float | None, dtype):
    """One snapshot under recon.prior auto, before any reconstruction: the still reading (T,
    H, W) where it shows no motion (coded_exposure_still.hold_still), denoised given the noise
    level `sigma` (internal scale) or at its own estimate; else None. The report says why it
    was or was not tested."""
    why = _not_tested(spec, use_pdhg, y)
    if why is not None:
        return None, {"used": False, "reason": "not tested: " + why}
    # a level given as a number is the lab's; else (none, or "estimate": an upper bound on
    # textures) the still reading estimates its own
    given = sigma if isinstance(spec.recon.noise_sigma, float | int) else None
    return hold_still(np.asarray(y), np.asarray(mask), terms, dtype, given)


STILL_READING = {
    "prior": "none: the still reading",
    "prior_reason": "one snapshot that shows no motion: every sub-frame is the snapshot over "
    "its code sum (still_scene), so no reconstruction is run",
    "solver": "none",
    "solver_reason": "the still reading needs none",
    "quality_mode": False,
}


def _pdhg(
    spec: JobSpec, op, y, sigma: float | None, progress, data_terms=None
) -> tuple[jnp.ndarray, Trace, dict]:
    recon = spec.recon
    if (
        data_terms is not None
    ):  # the data term over the linear measurements only (PDHG has no bound)
        linear = jnp.asarray(data_terms == 1, y.dtype)
        op = Diagonal(linear) @ op
        y = y * linear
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
        int(np.prod(y.shape)) if data_terms is None else int(np.count_nonzero(data_terms == 1)),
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

    terms, validity = data_terms_of(recon.saturation_level, meas, arrays.get("bad_pixels"))
    linear = terms == 1
    code_sum = np.sum(mask, axis=0)
    observed = code_sum > 0
    level = np.where(observed, meas / np.where(observed, code_sum, 1), 0)
    scale, scale_reason = data_scale(recon.data_scale, level, observed[None] & linear)
    y = jnp.asarray(meas / np.asarray(scale, dtype))
    data_terms = None if linear.all() else jnp.asarray(terms)  # None: every measurement linear
    if spec.model.mask_offset is not None:  # the scale again, from the mask as used
        mask, drift = resolve_mask_offset(
            spec.model.mask_offset, mask, np.asarray(y), CodedExposure, terms
        )
        code_sum = np.sum(mask, axis=0)
        observed = code_sum > 0
        level = np.where(observed, meas / np.where(observed, code_sum, 1), 0)
        scale, scale_reason = data_scale(recon.data_scale, level, observed[None] & linear)
        y = jnp.asarray(meas / np.asarray(scale, dtype))
    else:
        drift = {"mask_offset": None, "mask_offset_reason": "null: the mask as given"}
    unobserved = int(np.count_nonzero(~observed))
    if spec.model.bayer is not None:
        prepared = Prepared(
            meas, mask, y, scale, scale_reason, data_terms,
            {**drift, **validity, "unobserved_pixels": unobserved},
        )  # fmt: skip
        return solve_colour(spec, prepared, progress)
    op = CodedExposure(jnp.asarray(mask), snapshots=meas.shape[0])

    if recon.noise_sigma == "estimate":
        try:
            noise_sigma, noise_reason = estimate_coded_noise(meas, mask, linear)
        except ValueError as exc:
            raise InputProblem(
                f"recon.noise_sigma 'estimate' cannot be made here ({exc}); give the noise "
                "level as a number."
            ) from None
    elif recon.noise_sigma is None:
        noise_sigma, noise_reason = None, "not given"
    else:
        noise_sigma, noise_reason = recon.noise_sigma, "given by recon.noise_sigma"
    sigma = None if noise_sigma is None else noise_sigma / scale
    quality_asked = recon.prior in ("auto", "nonlocal_lowrank")
    # with a noise level: the quality mode's noise-aware GAP where it is asked for (it beat
    # PDHG-TV on 8 of 12 zoo members at 1 and 3 % noise, by up to 8 dB), PDHG-TV otherwise
    use_pdhg = recon.solver == "pdhg" or (
        recon.solver == "auto" and bool(sigma) and not quality_asked
    )
    t0 = time.perf_counter()
    held, still = _still_scene(spec, use_pdhg, y, mask, terms, sigma, dtype)
    if held is not None:
        x = jnp.asarray(held)
        trace = Trace(solver="still_reading", stop_reason="read as a still scene (still_scene)")
        trace.solve_s = time.perf_counter() - t0
        chosen = {**STILL_READING, "quality": recon.quality}
    elif use_pdhg:
        x, trace, chosen = _pdhg(spec, op, y, sigma, progress, data_terms)
    else:
        x, trace, chosen = _gap(spec, op, y, progress, sigma, data_terms)

    # the residual over the linear measurements
    residual = float(operator_misfit(op, x, y, jnp.asarray(linear, y.dtype)))

    warnings = excluded_warnings(validity)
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
        "noise_sigma": noise_sigma,
        "noise_sigma_reason": noise_reason,
        "unobserved_pixels": unobserved,
        "still_scene": still,
        **drift,
        **validity,
    }
    x_out = np.asarray(x) * np.asarray(scale, dtype)
    return SystemOutcome(x=x_out, trace=trace, residual=residual, model=model, warnings=warnings)
