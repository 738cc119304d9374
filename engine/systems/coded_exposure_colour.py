"""coded_exposure with `model.bayer`: a colour sensor's raw mosaic -> (K*T, H, W, 3) linear RGB,
reconstructed at full resolution by GAP with colour-coupled TV (engine.colour). One snapshot
that shows no motion is one still colour image; one that moves is also tried as one colour
image panning at one velocity (coded_exposure_colour_panning), unless recon.quality is fast."""

from __future__ import annotations

import time
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from api_schemas import JobSpec
from engine.auto.holdout import held_out_split, held_out_squared
from engine.colour import CHROMA_WEIGHT_FACTOR, colour_mask, colour_of_pixels
from engine.measurement_validity import excluded_warnings
from engine.operators import CodedExposure
from engine.solvers import gap_denoise
from engine.solvers.common import operator_misfit
from engine.solvers.driver import ProgressCallback, Trace
from engine.systems import coded_exposure_colour_panning as colour_panning
from engine.systems.coded_exposure_colour_still import (
    denoise_mosaic_reading,
    mosaic_noise_sigma,
    mosaic_still_test,
)
from engine.systems.coded_exposure_panning import not_tried, panning_report
from engine.systems.common import SystemOutcome

# Fitted on colour scenes seeds 0-5 (scenes.colour, 64 x 64, 0.5-2 px per sub-frame, all four
# patterns) from per-frame or 3-D TV, luminance weight {0.05 .. 0.6}, chroma factor {1 .. 10},
# {60, 120, 200} iterations; checked on seeds 10-15 with 0-1 % noise (tests/engine/test_colour.py).
DENOISER = "tv_colour_3d"  # 3-D TV: +1.8 dB median over per-frame TV's +0.9
TV_WEIGHT = 0.2
TV_INNER = 10
GAP_ITERATIONS = 60


@dataclass
class Prepared:
    """What coded_exposure.solve has read from the capture before it forks for colour."""

    meas: np.ndarray  # (K, H, W) raw mosaic, input units
    mask: np.ndarray  # (T, H, W), drift applied
    y: jnp.ndarray  # meas on the internal scale
    scale: float
    scale_reason: str
    terms: jnp.ndarray | None
    model: dict  # drift, validity and other report fields


def _still_colour(spec: JobSpec, prepared: Prepared, weight: float, progress):
    """One snapshot under recon.prior auto that shows no motion (coded_exposure_still's
    test on each phase of the mosaic, pooled: mosaic_still_test, run before any
    reconstruction): one still colour image,
    whose mask is the code sum, by GAP with the same colour TV (each pixel's own colour is
    then its reading; the prior gives the other two), held for every sub-frame; the reading
    first denoised where its own noise estimate finds noise (coded_exposure_colour_still).
    Returns (x, trace), or (None, None) where the capture is not read still; and the report."""
    k = prepared.meas.shape[0]
    if k > 1 or spec.recon.prior != "auto":
        why = "more than one snapshot" if k > 1 else f"recon.prior {spec.recon.prior!r}"
        return None, None, {"used": False, "reason": f"not tested: {why}"}
    frames = prepared.mask.shape[0]
    terms = (
        np.ones(prepared.meas.shape, np.int8)
        if prepared.terms is None
        else np.asarray(prepared.terms)
    )
    still, report, parts = mosaic_still_test(
        np.asarray(prepared.y), np.asarray(prepared.mask), terms
    )
    if not still:
        return None, None, report
    y, report = _denoised(prepared.y, parts, report)
    code_sum = np.asarray(prepared.mask).sum(axis=0, keepdims=True)
    op = CodedExposure(jnp.asarray(colour_mask(code_sum, spec.model.bayer)), snapshots=1)
    image, still_trace = gap_denoise(
        op,
        y,
        DENOISER,
        weight,
        TV_INNER,
        max_iter=spec.recon.max_iter or GAP_ITERATIONS,
        tol=spec.recon.tol,
        time_budget_s=spec.recon.time_budget_s,
        progress=progress,
        terms=prepared.terms,
    )
    still_trace.stop_reason += "; read as a still scene (still_scene)"
    reason = report["reason"] + (
        ": one colour image whose mask is the code sum, GAP with the same colour TV, held "
        "for every sub-frame"
    )
    if report.get("denoise", {}).get("used"):
        reason += "; its reading first " + report["denoise"]["reason"]
    return jnp.tile(image, (frames, 1, 1)), still_trace, {**report, "reason": reason}


def _denoised(y, parts: dict, report: dict) -> tuple[jnp.ndarray, dict]:
    """The still snapshot y (1, H, W) with its linear pixels' reading denoised at the mosaic's
    own noise estimate (coded_exposure_colour_still); clipped and unseen pixels as they are."""
    reading, code_sum, valid = parts["reading"], parts["code_sum"], parts["valid"]
    sigma, report["noise_sigma_estimate"] = mosaic_noise_sigma(reading, code_sum, valid)
    if not sigma:
        return y, report
    denoised, report["denoise"] = denoise_mosaic_reading(reading, code_sum, valid, sigma)
    cleaned = np.where(valid, denoised * code_sum, np.asarray(y)[0])[None]
    return jnp.asarray(cleaned, y.dtype), report


def _snapshot_pan(spec: JobSpec, prepared: Prepared, weight: float, k: int, cost: Trace):
    """coded_exposure_colour_panning's candidate on snapshot k alone, searched and judged on
    the central window against the colour GAP fitted there without the held-out tenth: (its
    video (T, H, W, 3), the final fit's trace) where it wins its verdict, else (None, None);
    and the report. The candidate's times go to `cost`."""
    frames, h, w = prepared.mask.shape
    colours = colour_of_pixels(spec.model.bayer, h, w)
    t0 = time.perf_counter()
    window = colour_panning.sensor_window(prepared.y.shape)
    here = (slice(k, k + 1), *window)
    mask = jnp.asarray(prepared.mask)[(slice(None), *window)]
    y = prepared.y[here]
    terms = None if prepared.terms is None else jnp.asarray(prepared.terms)[here]
    split = held_out_split(y, terms)
    op = CodedExposure(jnp.asarray(colour_mask(np.asarray(mask), spec.model.bayer)), snapshots=1)
    x, _ = gap_denoise(
        op, y, DENOISER, weight, TV_INNER, max_iter=GAP_ITERATIONS, terms=split.fit_terms
    )
    squared = held_out_squared(op.forward(x), y, split)
    video = jnp.transpose(jnp.reshape(x, (frames, 3, *x.shape[-2:])), (0, 2, 3, 1))
    cost.solve_s += time.perf_counter() - t0
    pan = colour_panning.candidate(
        mask, colours[window], y, split, squared, video, "colour GAP", cost
    )
    if not pan["used"]:
        return None, None, pan
    t0 = time.perf_counter()
    snapshot_terms = None if prepared.terms is None else prepared.terms[k : k + 1]
    video, trace = colour_panning.reconstruct(
        prepared.mask, colours, prepared.y[k : k + 1], pan, snapshot_terms
    )
    trace.solve_s = time.perf_counter() - t0
    trace.stop_reason = colour_panning.stop_reason(pan, trace)
    return video, trace, pan


def _as_gap_frames(video: np.ndarray) -> np.ndarray:
    """An RGB video (T, H, W, 3) laid out as the colour GAP's x: (3T, H, W), (sub-frame, colour)."""
    t, h, w, _ = video.shape
    return np.transpose(video, (0, 3, 1, 2)).reshape(3 * t, h, w)


def _panning(spec: JobSpec, prepared: Prepared, weight: float):
    """Each moving snapshot tried alone as one colour image panning at one velocity
    (_snapshot_pan): the pans that won, by snapshot ({k: (video, trace)}), the candidate's
    cost, and the report (one snapshot's as it is; several: panning.panning_report's)."""
    recon = spec.recon
    why = colour_panning.why_not_tried(
        recon.quality, recon.weight is not None, recon.time_budget_s is not None
    )
    cost = Trace(solver="colour_panning")
    if why is not None or recon.prior != "auto":
        return {}, cost, not_tried(why or f"recon.prior {recon.prior!r}: the GAP's prior")
    won, pans = {}, []
    for k in range(prepared.meas.shape[0]):
        video, trace, pan = _snapshot_pan(spec, prepared, weight, k, cost)
        pans.append(pan)
        if video is not None:
            won[k] = (video, trace)
    return won, cost, panning_report(pans)


def solve_colour(
    spec: JobSpec, prepared: Prepared, progress: ProgressCallback | None
) -> SystemOutcome:
    recon, pattern = spec.recon, spec.model.bayer
    k = prepared.meas.shape[0]
    frames, h, w = prepared.mask.shape
    op = CodedExposure(jnp.asarray(colour_mask(prepared.mask, pattern)), snapshots=k)
    weight = TV_WEIGHT if recon.weight is None else recon.weight
    x, trace, still = _still_colour(spec, prepared, weight, progress)
    pan = {"used": False, "tried": False, "reason": "not tried: the capture is read still"}
    if x is None:
        won, cost, pan = _panning(spec, prepared, weight)
        if k == 1 and won:
            video, trace = won[0]
            x = jnp.asarray(_as_gap_frames(video))
        else:
            x, trace = gap_denoise(
                op,
                prepared.y,
                DENOISER,
                weight,
                TV_INNER,
                max_iter=recon.max_iter or GAP_ITERATIONS,
                tol=recon.tol,
                time_budget_s=recon.time_budget_s,
                progress=progress,
                terms=prepared.terms,
            )
            for s, (video, fit) in won.items():
                x = x.at[3 * frames * s : 3 * frames * (s + 1)].set(_as_gap_frames(video))
                trace.solve_s += fit.solve_s
                trace.compile_s += fit.compile_s
            if won:
                trace.stop_reason += (
                    f"; snapshots {sorted(won)} one colour image panning at one velocity each"
                )
        trace.solve_s += cost.solve_s
        trace.compile_s += cost.compile_s
    linear = 1.0 if prepared.terms is None else jnp.asarray(prepared.terms == 1, x.dtype)
    residual = float(operator_misfit(op, x, prepared.y, linear))
    video = np.asarray(x).reshape(k * frames, 3, h, w).transpose(0, 2, 3, 1)
    model = {
        "system": "coded_exposure",
        "bayer": pattern,
        "snapshots": k,
        "frames_per_snapshot": frames,
        "frame_shape": [h, w],
        "prior": DENOISER,
        "prior_reason": (
            "a Bayer capture: each pixel measures one colour, so the other two come from the "
            "prior; 3-D TV (rows, columns, sub-frames) on an orthonormal luminance / chroma "
            f"basis, the chroma {CHROMA_WEIGHT_FACTOR:g}x the weight, couples the colours at "
            "full resolution"
        ),
        "solver": "gap_accelerated",
        "solver_reason": "GAP: A A^T stays diagonal with one colour per pixel",
        "weight": float(weight),
        "weight_reason": "given by recon.weight"
        if recon.weight is not None
        else f"{TV_WEIGHT:g} on the internal [0, 1] scale (luminance), fitted on colour zoo scenes",
        "data_scale": prepared.scale,
        "data_scale_reason": prepared.scale_reason,
        "still_scene": still,
        "global_translation": pan,
        **prepared.model,
    }
    if pan["used"] and "replaced_snapshots" not in pan:
        model |= colour_panning.model_fields(pan)
    elif pan["used"]:
        model["prior"] += f"; snapshots {pan['replaced_snapshots']} one panning image each"
    return SystemOutcome(
        x=video * np.asarray(prepared.scale, video.dtype),
        trace=trace,
        residual=residual,
        model=model,
        warnings=excluded_warnings(prepared.model),
    )
