"""single_pixel: one number per micro-mirror pattern -> an image, or F frames.

Hadamard patterns go through the fast Walsh-Hadamard operator (no matrix held); uploaded and
Rademacher patterns are one dense (M, N) int8/float matrix. Recovery: PDHG on
0.5 ||A x - y||^2 + w TV(x) (per frame) or + w ||db2 wavelets of x||_1, x >= 0.
With F > 1 and dual-scale patterns the video is CS-MUVI's (engine.systems.single_pixel_video);
otherwise, or with `video: independent`, each window is recovered as its own frame.
"""

from __future__ import annotations

from dataclasses import replace

import jax.numpy as jnp
import numpy as np

from api_schemas import JobSpec
from api_schemas.systems.single_pixel import (
    dual_scale_parts,
    hadamard_indices,
    low_resolution_signs,
    rademacher_patterns,
)
from engine.errors import SolverDiverged
from engine.operators.single_pixel import DensePatterns, DualScalePatterns, HadamardPatterns
from engine.operators.transforms import Wavelet
from engine.priors.base import L1
from engine.solvers import pdhg, pdhg_sweep
from engine.solvers.common import relative_misfit, relative_residual
from engine.solvers.driver import ProgressCallback
from engine.systems.common import SystemOutcome, data_scale
from engine.systems.single_pixel_video import VideoSettings, flow_recovery, previews, upsample

# On the internal [0, 1] scale with A scaled by 1/sqrt(N); from a sweep on the simulated
# 64x64 scene (scenes.single_pixel) at 10% measurements. Used as given weights only when the
# capture is too small to hold measurements out (below); otherwise the weight is chosen per
# capture: on the scene zoo at 16 % (32x32 and 64x64, sample seed 3) the best weight per
# member ran from 2.5e-4 to 2e-3, and the fixed 8e-3 lost 4.1 dB on average to it.
TV_WEIGHT, WAVELET_WEIGHT, ITERATIONS = 8e-3, 8e-3, 1000
# The weight by hold-out: each candidate is fitted without every HOLD_OUT_EVERY-th measurement
# (never the first: with Hadamard patterns it is the image's mean), and the one that predicts
# those measurements best is used for the full fit. On that zoo sample it lands 0.04 dB below
# the best of the same grid chosen with the ground truth; with 300 iterations per candidate
# instead of the full 1000 it chose too strong a weight (1.1 dB below).
WEIGHT_CANDIDATES = (2.5e-4, 5e-4, 1e-3, 2e-3, 4e-3, 8e-3)
HOLD_OUT_EVERY, CV_ITERATIONS, MIN_HELD_OUT = 10, 1000, 8
# CS-MUVI, same scale; from sweeps on scenes.simulate_single_pixel_video at 64x64x16, 256
# measurements per frame (frame by frame: 27.1 dB). A strong quadratic coupling is best with
# the true flow (35.9 dB) but turns the preview flow's errors into artefacts (25.6); the L1
# coupling at 3e-3 gave 30.1 with it, and rounds with the flow of the last round's video
# 30.6, 30.9, 31.0.
VIDEO = VideoSettings(
    tv_weight=3e-4,
    flow_l1_weight=3e-3,
    flow_quadratic_weight=0.1,
    first_alpha=0.2,
    later_alpha=0.05,
    rounds=4,
    iterations=100,
    cg_steps=20,
)


def operator_for(model, arrays: dict, m: int, dtype):
    h, w = model.image_shape
    gen = model.patterns_generator
    if gen is None:
        patterns = arrays["patterns"]
        stored = patterns.astype(np.int8) if np.all(np.abs(patterns) <= 1) else patterns
        return DensePatterns(stored, model.frames, dtype), "uploaded, dense"
    if gen.type == "dual_scale":
        parts = dual_scale_parts(gen, m, (h, w))
        low = low_resolution_signs(parts, m)
        op = DualScalePatterns(
            low, parts["codes"], parts["choice"], gen.block, model.frames, (h, w), dtype
        )
        return op, f"dual_scale seed {gen.seed} block {gen.block}, per-block codes (no matrix)"
    if gen.type == "hadamard_scrambled":
        rows, cols = hadamard_indices(gen, m, h * w)
        return HadamardPatterns(rows, cols, model.frames, (h, w), dtype), (
            f"hadamard_scrambled seed {gen.seed}, fast Walsh-Hadamard (no matrix held)"
        )
    patterns = rademacher_patterns(gen, m, (h, w))
    return DensePatterns(patterns, model.frames, dtype), f"rademacher seed {gen.seed}, dense int8"


def weight_key(kwargs: dict) -> str:
    return "tv_weight" if "tv_weight" in kwargs else "l1_weight"


def weight_by_hold_out(op, y, kwargs: dict, start, m: int, dtype) -> tuple[float, dict]:
    """The candidate weight whose fit without every HOLD_OUT_EVERY-th measurement predicts
    those measurements best; the relative prediction error of each."""
    from engine.operators.base import Diagonal

    index = np.arange(m)
    held = (index % HOLD_OUT_EVERY == HOLD_OUT_EVERY - 1) & (index > 0)
    keep = jnp.asarray(~held, dtype)
    fit_op = Diagonal(keep) @ op
    y_fit = y * keep
    xs, finite, _ = pdhg_sweep(
        fit_op,
        y_fit,
        weight_key(kwargs),
        WEIGHT_CANDIDATES,
        nonnegative=True,
        iterations=CV_ITERATIONS,
        x0=start,
        **{k: v for k, v in kwargs.items() if k != weight_key(kwargs)},
    )
    scores = {}
    for candidate, x, ok in zip(WEIGHT_CANDIDATES, xs, finite, strict=True):
        if ok:  # a candidate that diverged is not scored
            scores[f"{candidate:g}"] = float(relative_misfit(op.forward(x), y, 1 - keep))
    if not scores:
        raise SolverDiverged("single_pixel weight choice", CV_ITERATIONS)
    best = min(scores, key=scores.get)
    return float(best), scores


def solve(
    spec: JobSpec,
    arrays: dict[str, np.ndarray],
    dtype: np.dtype,
    progress: ProgressCallback | None = None,
) -> SystemOutcome:
    model, recon = spec.model, spec.recon
    meas = arrays["measurements"].astype(dtype)
    m = meas.shape[0]
    op, source = operator_for(model, arrays, m, dtype)
    n = op.n
    meas = meas * op.scale  # the raw sums <pattern_m, x>, on the operator's 1/sqrt(N) scale
    # the back-projection keeps about M/N of the image per window: undo that share
    back = np.asarray(op.adjoint(jnp.asarray(meas, dtype)))
    level = np.abs(back) * (n / op.per_window)
    scale, scale_reason = data_scale(recon.data_scale, level, np.ones(level.shape, bool))
    y = jnp.asarray(meas / np.asarray(scale, dtype))

    if model.prior == "tv":
        weight = TV_WEIGHT if recon.weight is None else recon.weight
        kwargs = {"tv_weight": weight, "tv_ndim": 2}
    else:
        weight = WAVELET_WEIGHT if recon.weight is None else recon.weight
        kwargs = {
            "l1_weight": weight,
            "l1_transform": Wavelet(op.in_shape, 2, "db2", levels=3, dtype=dtype),
        }
    gen = model.patterns_generator
    flow_video = (
        model.frames > 1
        and gen is not None
        and gen.type == "dual_scale"
        and model.video != "independent"
    )
    video_report = None
    weight_scores = None
    start = None
    if gen is not None and gen.type == "dual_scale":
        start = upsample(previews(op, meas / op.scale) / scale, model.image_shape)
    if flow_video:
        settings = VIDEO
        prior = None
        if model.prior == "tv":
            weight = VIDEO.tv_weight if recon.weight is None else recon.weight
            settings = replace(VIDEO, tv_weight=weight)
        else:
            prior = L1(weight, kwargs["l1_transform"])
        if recon.max_iter:
            settings = replace(settings, iterations=recon.max_iter)
        x, trace, video_report = flow_recovery(
            op,
            y,
            start,
            settings,
            prior,
            tol=recon.tol,
            time_budget_s=recon.time_budget_s,
            progress=progress,
        )
    else:
        if (
            recon.weight is None
            and model.frames == 1  # windows of a video: one fit, at the default weight
            and recon.time_budget_s is None  # a budget: one fit, at the default weight
            and m // HOLD_OUT_EVERY >= MIN_HELD_OUT
        ):
            weight, weight_scores = weight_by_hold_out(op, y, kwargs, start, m, dtype)
            kwargs = {**kwargs, weight_key(kwargs): weight}
        x, trace = pdhg(
            op,
            y,
            nonnegative=True,
            max_iter=recon.max_iter or ITERATIONS,
            tol=recon.tol,
            time_budget_s=recon.time_budget_s,
            progress=progress,
            x0=start,
            **kwargs,
        )
    residual = float(relative_residual(op, x, y))
    report_model = {
        "system": "single_pixel",
        "image_shape": list(model.image_shape),
        "frames": model.frames,
        "measurements_per_frame": op.per_window,
        "measurement_ratio": op.per_window / n,
        "patterns": source,
        "prior": model.prior,
        "weight": float(weight),
        "weight_reason": "given by recon.weight"
        if recon.weight is not None
        else (
            "default on the internal [0, 1] scale, from a sweep on a simulated scene"
            if weight_scores is None
            else f"of {len(WEIGHT_CANDIDATES)} candidates, the best predictor of every "
            f"{HOLD_OUT_EVERY}th measurement fitted without them"
        ),
        "weight_scores": weight_scores,
        "video": video_report
        if flow_video
        else ("each window recovered on its own" if model.frames > 1 else None),
        "data_scale": scale,
        "data_scale_reason": scale_reason,
    }
    warnings = []
    if model.frames > 1 and gen is not None and gen.type == "hadamard_scrambled":
        warnings.append(
            "hadamard_scrambled with frames > 1: only the first window holds row 0 (the "
            "all-ones pattern), so the other frames' mean brightness is barely measured."
        )
    return SystemOutcome(
        x=(np.asarray(x) * scale).astype(dtype),
        trace=trace,
        residual=residual,
        model=report_model,
        warnings=warnings,
    )
