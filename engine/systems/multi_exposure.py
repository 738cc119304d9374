"""multi_exposure: K frames blurred by different box lengths -> one sharp frame.

All K frames are deconvolved jointly (engine.deblur): where one box has a null, another does
not, unless the exposure set shares one, which is checked and warned about. With
blur_lengths_px "estimate", the direction (if not given), the alignment and a first speed are
the ones whose joint model leaves the smallest residual over all frames; with the boxes'
centres found there, the speed is read again by leaving each frame out (three frames or more)
and refined where the frames blurred by each other's boxes agree best
(engine.systems.multi_exposure_speed).

The regularisation weight (TV or l2) is chosen per capture by leaving each frame out in turn:
the weight whose fit to the other frames best predicts the frame left out. A rule from the
noise, fitted on one simulated scene, was up to 10x off on the scene zoo (smooth fields want a
larger weight than textures at the same noise), which lost up to 2 dB to the best single frame;
it is now only where the search starts (and what one frame gets).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from api_schemas import JobSpec
from engine import deblur
from engine.auto import estimate_noise_mad
from engine.auto.bracket import log_bracket_minimum
from engine.operators.multi_exposure import blur, box_otf
from engine.solvers.common import relative_misfit
from engine.solvers.driver import ProgressCallback, Trace
from engine.systems import multi_exposure_refine as refine_step
from engine.systems.common import SystemOutcome, data_scale
from engine.systems.multi_exposure_folds import (
    PAD_SLACK_PX,
    left_out_fits,
    left_out_misses,
    scored_margin,
)
from engine.systems.multi_exposure_offsets import estimate_offsets
from engine.systems.multi_exposure_speed import (
    cross_blur_direction,
    cross_blur_speed,
    left_out_speed,
)

# On the internal [0, 1] scale; from a sweep on the simulated scene (scenes.multi_exposure) at
# 1% noise, where the longest frame's MAD noise estimate was NOISE_REFERENCE. Other noise
# levels scale it by (estimate / reference)^1.5: the best weights of the same sweep at 0.5%,
# 1% and 2% noise (<= 5e-4, 1e-3, 2e-3..4e-3) follow that power.
TV_WEIGHT, NOISE_REFERENCE, NOISE_POWER = 1e-3, 0.011, 1.5
L2_WEIGHT = 2e-2
ADMM_ITERATIONS = 200
ESTIMATE_WEIGHT = 1e-3  # Tikhonov weight of the model whose residual scores a motion
NULL_LEVEL = 0.05  # every frame below 5% of its box envelope at one frequency: a shared null
SPEED_STEPS, DIRECTION_STEP_DEG, REFINE_PASSES = 41, 6.0, 3
REGULARIZERS = ("tv", "l2")  # what regularizer "auto" chooses between
# The left-out folds' TV fits run half the final solve's iterations: on zoo seeds 100, 11, 23,
# 41 and 53 (51 members) half and all of them ended at the same PSNR on every member (not
# tuned further); a capture's median time 1.8 -> 1.2 s
FOLD_ITERATION_SHARE = 2
# Leaving a frame out scores how well a fit predicts a *blurred* frame: errors at the high
# frequencies the box attenuates barely count, so the left-out minimum under-regularises
# (the predictive against the estimation risk). For l2 it sat one x2 step below the weight
# best against the truth on 7 of 9 smooth members of zoo seeds 100 and 11 (at it on the other
# two); twice the left-out weight is used (fitted there on the smooth family; checked on seed
# 23 and on the members of other families where l2 is chosen). TV's left-out weight showed no
# such bias (seed 100: the best weight below, at and above it), so it is used as found.
L2_LEFT_OUT_FACTOR = 2.0


# Where the boxes sit while the speed is sought, with frame_offsets_px "estimate": all centred
# on one point (registered), or each starting where its frame's exposure starts, along the
# motion or against it (the direction is only known modulo 180 degrees); the alignment with
# the lower residual is kept, and the offsets search then moves each box from there. Scored
# with centred boxes alone, frames that start at their exposures read their lengths 10-70 %
# off (zoo seeds 100, 11: a shapes pan +10.44 -> -0.33 dB, a smooth crossing object
# +3.43 -> -10.17, against the true lengths).
ALIGNMENTS = ("centred", "start", "end")
# The speed's left-out search (multi_exposure_speed) needs a joint fit to predict each frame
# from: with two frames, each was predicted by the other alone and a left-out refinement read
# 9 px boxes as 7.4 (bench model_based, -1.2..-1.8 dB); with three and four it gained 0.6-3.0 dB
MIN_FRAMES_FOR_LEFT_OUT_SPEED = 3


def _alignment_offsets(alignment: str, lengths: np.ndarray) -> np.ndarray | None:
    """The box centres (mean zero) of an alignment; None: all centred."""
    if alignment == "centred":
        return None
    return (lengths / 2 - np.mean(lengths / 2)) * (1.0 if alignment == "start" else -1.0)


def _estimate(frames, model, dtype) -> dict:
    exposures = np.asarray(model.exposures, float)
    speeds = np.linspace(0.0, model.max_blur_px / exposures.max(), SPEED_STEPS)
    directions = (
        np.arange(0.0, 180.0, DIRECTION_STEP_DEG)
        if model.direction_deg is None
        else np.asarray([model.direction_deg])
    )
    if isinstance(model.frame_offsets_px, list):
        alignments = ("given",)
    else:  # null says registered
        alignments = ALIGNMENTS if model.frame_offsets_px == "estimate" else ("centred",)
    weight = jnp.asarray(ESTIMATE_WEIGHT, dtype)
    reach = model.max_blur_px / 2
    if alignments == ("given",):
        reach += float(np.max(np.abs(model.frame_offsets_px)))
    pad = int(np.ceil(reach)) + PAD_SLACK_PX
    padded = deblur.pad_frames(frames, pad)
    shape = padded.shape[1:]

    def score(speed, direction, alignment):
        lengths = speed * exposures
        offsets = (
            np.asarray(model.frame_offsets_px, float)
            if alignment == "given"
            else _alignment_offsets(alignment, lengths)
        )
        otf = box_otf(shape, lengths, direction, dtype, offsets)
        return float(deblur.joint_residual(padded, otf, weight, pad=pad))

    by_alignment = {}
    for alignment in alignments:
        tried = [(score(s, d, alignment), s, d) for d in directions for s in speeds]
        best, speed, direction = min(tried)
        ds, dd = speeds[1] - speeds[0], DIRECTION_STEP_DEG
        for _ in range(REFINE_PASSES):  # a finer grid around the best, three times
            local_s = np.clip(speed + np.linspace(-ds, ds, 5), 0, None)
            local_d = (
                [direction]
                if model.direction_deg is not None
                else direction + np.linspace(-dd, dd, 5)
            )
            tried_local = [(score(s, d, alignment), s, d) for d in local_d for s in local_s]
            best, speed, direction = min([*tried_local, (best, speed, direction)])
            ds, dd = ds / 2, dd / 2
        by_alignment[alignment] = (best, speed, direction)
    alignment = min(by_alignment, key=lambda a: by_alignment[a][0])
    best, speed, direction = by_alignment[alignment]
    return {
        "speed_px_per_exposure": float(speed),
        "direction_deg": float(direction % 180.0),
        "blur_lengths_px": [float(v) for v in speed * exposures],
        "residual": best,
        "alignment": alignment,
        "residual_by_alignment": {a: v[0] for a, v in by_alignment.items()},
        "candidates": len(alignments) * (len(directions) * len(speeds) + REFINE_PASSES * 25),
    }


def _frame_weights(model, lengths, frames) -> tuple[np.ndarray, list[float] | None]:
    """The weights of the frames' data terms and, with 'noise', each frame's noise."""
    if model.frame_weights == "equal":
        return np.ones(len(lengths)), None
    if model.frame_weights == "noise":
        sigma = np.array([float(estimate_noise_mad(np.asarray(f))) for f in frames])
        sigma = np.maximum(sigma, 1e-6 * max(float(sigma.max()), 1e-12))
        return (sigma.min() / sigma) ** 2, [float(v) for v in sigma]
    exposure = np.asarray(model.exposures if model.exposures else lengths, float)
    exposure = np.maximum(exposure, 1e-12)
    return (exposure / exposure.max()) ** 2, None


def left_out_frames_score(frames, otf, border: int | tuple[int, int], fit, weight: float) -> float:
    """Each frame left out in turn: the squared miss of the fit to the other frames (at this
    weight) predicting it, summed."""
    total = sum(
        float(left_out_misses(x, frames, otf, j, border).sum())
        for j, _, _, x in left_out_fits(frames, otf, fit, weight)
    )
    return total if np.isfinite(total) else np.inf  # a fit that failed predicts nothing


class WeightChoice(NamedTuple):
    weight: float
    reason: str
    trials: list[list[float]] | None  # [weight, left-out score] of every weight tried
    score: float | None  # the best left-out score (None: not searched)


def _rule(regularizer: str, noise: float) -> tuple[float, str]:
    if regularizer == "tv":
        return TV_WEIGHT * (max(noise, 1e-6) / NOISE_REFERENCE) ** NOISE_POWER, (
            f"{TV_WEIGHT:g} x (noise {noise:.3g} / {NOISE_REFERENCE:g})^{NOISE_POWER:g}, the "
            "noise by MAD on the longest frame (swept on a simulated scene)"
        )
    return L2_WEIGHT, f"{L2_WEIGHT:g} on the internal [0, 1] scale (swept on a simulated scene)"


def _fit(regularizer: str, iterations: int):
    """fit(frames, otf, weight) -> the image, for this regulariser."""
    if regularizer == "tv":
        return lambda data, transfer, w: deblur.tv_deconvolve(data, transfer, w, iterations)[0]
    return lambda data, transfer, w: deblur.tikhonov(data, transfer, jnp.asarray(w, data.dtype))


def choose_weight(
    given,
    regularizer: str,
    noise: float,
    frames,
    otf,
    border: int | tuple[int, int],
    iterations,
    deadline=None,
    start: float | None = None,
):
    """recon.weight as given; with one frame the rule; else the weight whose fits best predict
    each left-out frame, searched from the rule (or from `start`: log_bracket_minimum, steps
    of x2), l2's then doubled (L2_LEFT_OUT_FACTOR). Past the `deadline` (a perf_counter time)
    no further weight is tried."""
    if given is not None:
        return WeightChoice(float(given), "given by recon.weight", None, None)
    rule, rule_reason = _rule(regularizer, noise)
    if start is not None:
        rule, rule_reason = start, "the best weight of the last search"
    if frames.shape[0] < 2:
        return WeightChoice(rule, f"{rule_reason}; one frame leaves none out", None, None)
    fit = _fit(regularizer, iterations)
    cut = []

    def score(w: float) -> float:
        if deadline is not None and time.perf_counter() > deadline:
            cut.append(True)
        if cut:
            return np.inf  # reads as a rise: the search stops at the best so far
        return left_out_frames_score(frames, otf, border, fit, w)

    best, trials, ended = log_bracket_minimum(score, rule)
    trials = {w: v for w, v in trials.items() if np.isfinite(v)}
    if not trials:  # the budget was spent before the first fit (or every fit failed)
        why = "the time budget left no time to search" if cut else "every left-out fit failed"
        return WeightChoice(rule, f"{rule_reason}; {why}", None, np.inf)
    if cut:
        ended = "stopped there by the time budget (half of it for the search)"
    reason = (
        "left-one-frame-out: the weight whose fit to the other frames best predicts each "
        f"left-out frame (squared miss summed over the {frames.shape[0]} folds), searched from "
        f"{rule:.3g} ({rule_reason}); {ended}"
    )
    weight = best
    if regularizer == "l2":
        weight = best * L2_LEFT_OUT_FACTOR
        reason += (
            f"; l2 takes {L2_LEFT_OUT_FACTOR:g} x that minimum ({best:.3g}): scoring blurred "
            "frames under-regularises"
        )
    return WeightChoice(
        weight, reason, [[float(w), v] for w, v in sorted(trials.items())], trials[best]
    )


def choose_regularizer(
    option: str, given_weight, noise, frames, otf, border, iterations, deadline=None
):
    """(regulariser, its WeightChoice, why): as asked, or with `auto` whichever of TV and l2
    predicts the left-out frames better at its own best weight (TV with one frame)."""

    def weight_for(regularizer: str, given=None) -> WeightChoice:
        return choose_weight(given, regularizer, noise, frames, otf, border, iterations, deadline)

    if option != "auto":
        return option, weight_for(option, given_weight), "requested"
    if given_weight is not None:  # the default was TV before `auto`: a weight is TV's
        why = "auto: recon.weight given, which is TV's (name l2 for an l2 weight)"
        return "tv", weight_for("tv", given_weight), why
    if frames.shape[0] < 2:
        return "tv", weight_for("tv"), "auto: one frame leaves none out to compare by; TV"
    choices = {reg: weight_for(reg) for reg in REGULARIZERS[::-1]}  # l2 first: closed form
    best = min(choices, key=lambda reg: choices[reg].score)
    scores = ", ".join(f"{reg} {c.score:.4g}" for reg, c in choices.items())
    why = (
        "auto: the regulariser whose fit at its own left-out weight best predicts the "
        f"left-out frames ({scores})"
    )
    return best, choices[best], why


def _scored_margin(lengths, offsets, shape) -> int:
    """How far inside the frame's border a left-out frame's miss is not counted: a blur's reach
    (half the longest box plus the largest offset). Within it the reflected padding is not the
    blur of any scene, and scoring it there chose too large weights (0.9-1.5 dB lost on five
    shapes and smooth members of zoo seed 100); shrunk by multi_exposure_folds.scored_margin."""
    reach = int(np.ceil(max(lengths) / 2 + np.max(np.abs(offsets))))
    return scored_margin(reach, min(shape))


def _weighted_noise(frames, frame_noise, weights) -> float:
    """The weighted frames' smallest noise level (each frame's by MAD)."""
    if frame_noise is None:
        frame_noise = [float(estimate_noise_mad(np.asarray(f))) for f in frames]
    return float(np.min(np.asarray(frame_noise) * np.sqrt(weights)))


def _refine(x, frames, otf, border, iterations, weight, sigma, seconds_left, inside) -> dict:
    """The TV result x refined with the non-local prior where leaving each frame out says it
    predicts better (engine.systems.multi_exposure_refine); the report's entry, with "x"."""
    entry = {"used": False, "x": x}
    if min(x.shape) < refine_step.CONFIG.patch:
        return entry | {"reason": "the frame is smaller than the refinement's patches"}
    if seconds_left is not None and seconds_left <= 0:
        return entry | {"reason": "the time budget was spent before it"}
    if not sigma > 0:  # noise-free frames: the schedule (in units of the noise) is empty
        return entry | {"reason": "the frames' estimated noise is zero: nothing to refine"}
    fit = _fit("tv", iterations)
    helps, z, why = refine_step.refinement_helps(frames, otf, border, fit, weight, sigma)
    entry |= {"reason": why, "z": z}
    if helps:
        refined = refine_step.refine(frames, otf, x, sigma, inside)
        if bool(jnp.all(jnp.isfinite(refined))):
            return entry | {"used": True, "x": refined}
        entry["reason"] += "; the refinement was not finite: TV as it is"
    return entry


def solve(
    spec: JobSpec,
    arrays: dict[str, np.ndarray],
    dtype: np.dtype,
    progress: ProgressCallback | None = None,
) -> SystemOutcome:
    model, recon = spec.model, spec.recon
    meas = arrays["measurements"].astype(dtype)
    if meas.ndim == 2:
        meas = meas[None]
    scale, scale_reason = data_scale(recon.data_scale, meas, np.ones(meas.shape, bool))
    frames = jnp.asarray(meas / np.asarray(scale, dtype))
    shape = frames.shape[1:]

    trace = Trace(solver="")
    estimate = {}
    if model.blur_lengths_px == "estimate":
        t0 = time.perf_counter()
        estimate = _estimate(frames, model, dtype)
        trace.solve_s += time.perf_counter() - t0
        lengths, direction = estimate["blur_lengths_px"], estimate["direction_deg"]
    else:
        lengths, direction = list(model.blur_lengths_px), float(model.direction_deg)
    offsets_reason = "given"
    if model.frame_offsets_px is None:
        offsets, offsets_reason = np.zeros(len(lengths)), "registered (all boxes centred)"
    elif model.frame_offsets_px == "estimate":
        t0 = time.perf_counter()
        offsets, found = estimate_offsets(frames, lengths, direction, dtype)
        trace.solve_s += time.perf_counter() - t0
        offsets_reason = found["reason"]
    else:
        offsets = np.asarray(model.frame_offsets_px, float)
    if estimate:
        t0 = time.perf_counter()
        estimating_offsets = model.frame_offsets_px == "estimate"
        if len(lengths) >= MIN_FRAMES_FOR_LEFT_OUT_SPEED:
            weights, _ = _frame_weights(model, lengths, frames)
            noise0 = float(estimate_noise_mad(np.asarray(frames[int(np.argmax(lengths))])))

            last = {}  # each speed's weight search starts at the last one's best weight

            def best_left_out(data, transfer, border):
                choice = choose_weight(  # l2: closed form, no iterations
                    None, "l2", noise0, data, transfer, border, 1, start=last.get("weight")
                )
                if choice.trials:
                    last["weight"] = min(choice.trials, key=lambda trial: trial[1])[0]
                return choice.score

            lengths, estimate["left_out"] = left_out_speed(
                frames, model.exposures, direction, offsets, model.max_blur_px, dtype,
                np.sqrt(weights), best_left_out,
            )  # fmt: skip
            if estimating_offsets:
                offsets, found = estimate_offsets(frames, lengths, direction, dtype, around=offsets)
                offsets_reason += "; " + found["reason"]
        else:
            estimate["left_out"] = {
                "reason": "not searched: with two frames, each left out is predicted by the "
                "other alone, which favours short boxes",
            }
        lengths, estimate["cross_blur"] = cross_blur_speed(
            frames, model.exposures, direction, offsets, model.max_blur_px, dtype,
            lengths[0] / float(model.exposures[0]),
        )  # fmt: skip
        if model.direction_deg is None:
            direction, estimate["direction_refinement"] = cross_blur_direction(
                frames, lengths, direction, offsets, model.max_blur_px, dtype
            )
            estimate["direction_deg"] = direction
        if estimating_offsets and (estimate["cross_blur"]["used"] or model.direction_deg is None):
            offsets, found = estimate_offsets(frames, lengths, direction, dtype, around=offsets)
            offsets_reason += "; " + found["reason"]
        estimate["blur_lengths_px"] = lengths
        estimate["speed_px_per_exposure"] = lengths[0] / float(model.exposures[0])
        trace.solve_s += time.perf_counter() - t0
    pad = int(np.ceil(max(lengths) / 2 + np.max(np.abs(offsets)))) + PAD_SLACK_PX
    padded = deblur.pad_frames(frames, pad)
    otf = box_otf(padded.shape[1:], jnp.asarray(lengths, dtype), direction, dtype, offsets)
    # weighted least squares by scaling frame k and its transfer function by sqrt(w_k)
    weights, frame_noise = _frame_weights(model, lengths, frames)
    root = jnp.asarray(np.sqrt(weights), dtype)[:, None, None]
    weighted_frames, weighted_otf = padded * root, otf * root

    noise = float(estimate_noise_mad(np.asarray(frames[int(np.argmax(lengths))])))
    iterations = recon.max_iter or ADMM_ITERATIONS
    t0 = time.perf_counter()
    budget = recon.time_budget_s
    border = pad + _scored_margin(lengths, offsets, shape)  # where left-out frames are scored
    regularizer, choice, regularizer_reason = choose_regularizer(
        model.regularizer, recon.weight, noise, weighted_frames, weighted_otf, border,
        max(iterations // FOLD_ITERATION_SHARE, 1),
        None if budget is None else t0 + max(budget - trace.solve_s, 0.0) / 2,
    )  # fmt: skip
    weight = choice.weight
    cv_seconds = time.perf_counter() - t0
    # the final solve fits only the recorded pixels: the padding is unknown scene, not data
    x, solved = deblur.deconvolve_unknown_boundary(
        weighted_frames,
        weighted_otf,
        weight,
        pad,
        regularizer,
        iterations,
        x0=deblur.tikhonov(weighted_frames, weighted_otf, jnp.asarray(weight, dtype))
        if regularizer == "l2"
        else None,
        tol=recon.tol,
        time_budget_s=None if budget is None else max(budget - trace.solve_s - cv_seconds, 0),
        progress=progress,
    )
    solved.solve_s += trace.solve_s + cv_seconds
    trace = solved

    refinement = {"used": False, "reason": "l2 chosen: the refinement is TV's"}
    if recon.quality == "fast":
        refinement["reason"] = "recon.quality fast: the joint deconvolution alone"
    elif regularizer == "tv":
        t0 = time.perf_counter()
        refinement = _refine(
            x, weighted_frames, weighted_otf, border,
            max(iterations // FOLD_ITERATION_SHARE, 1), weight,
            _weighted_noise(frames, frame_noise, weights),
            None if budget is None else budget - trace.solve_s, pad,
        )  # fmt: skip
        x = refinement.pop("x")
        trace.solve_s += time.perf_counter() - t0
    x = x[pad:-pad, pad:-pad]
    otf = box_otf(shape, jnp.asarray(lengths, dtype), direction, dtype, offsets)
    worst, where = deblur.shared_null(np.asarray(otf), lengths, direction)
    warnings = []
    if worst < NULL_LEVEL:
        warnings.append(
            f"the exposure set shares a spectral null: at frequency (fy, fx) = ({where[0]:.3g}, "
            f"{where[1]:.3g}) cycles/px every frame keeps under {100 * NULL_LEVEL:g}% of what its "
            "box passes elsewhere at that frequency, so detail there is lost; choose blur "
            "lengths whose nulls m/L do not coincide (e.g. co-prime exposures)."
        )
    residual = float(relative_misfit(blur(x, otf), frames))
    report_model = {
        "system": "multi_exposure",
        "frames": int(frames.shape[0]),
        "blur_lengths_px": [float(v) for v in lengths],
        "direction_deg": float(direction),
        "lengths_source": "estimated" if estimate else "given",
        "regularizer": regularizer,
        "regularizer_reason": regularizer_reason,
        "frame_weights": [float(v) for v in weights],
        "frame_weights_reason": {
            "equal": "equal, as asked",
            "exposure": "(exposure_k / exposure_max)^2: brightness-normalised, "
            "read-noise-limited frames",
            "noise": "(sigma_min / sigma_k)^2, each frame's noise sigma_k by MAD of its "
            "finest wavelet band",
        }[model.frame_weights],
        "frame_noise": frame_noise,
        "frame_offsets_px": [float(v) for v in offsets],
        "frame_offsets_reason": offsets_reason,
        "boundary": f"frames padded by {pad} px of unknown scene: the final solve fits only "
        "the recorded pixels, the scene is not taken to wrap (the weight's left-out fits use the "
        "frames reflected into the padding)",
        "weight": float(weight),
        "weight_reason": choice.reason,
        "refinement": refinement,
        "weight_trials": choice.trials,
        "noise_estimate": noise,
        "shared_null_ratio": worst,
        "shared_null_ratio_at": list(where),
        "data_scale": scale,
        "data_scale_reason": scale_reason,
    }
    if estimate:
        report_model["estimate"] = estimate
    x_out = np.asarray(x) * np.asarray(scale, dtype)
    return SystemOutcome(
        x=x_out.astype(dtype), trace=trace, residual=residual, model=report_model, warnings=warnings
    )
