"""p2c2 (Reddy et al.): coded exposure seen by a sensor s times coarser.

A A^T is diagonal here too (each low-resolution pixel sums its own s x s block), so GAP's exact
projection applies. Recovery:
1. GAP with 3-D TV (the sub-frames coupled), started from the naive reading: each coarse
   pixel's level (measurement / binned code sum) bilinearly upsampled and held. GAP-TV per
   frame from A^T y, as before, landed below that naive reading on most of the scene zoo
   (-5.8 to +2 dB, median -3.6) and 6 dB below it on a textured disc.
2. Optical flow on that video, forward and backward, keeping only pixels where the two cancel
   (occlusions fail the check).
3. GAP again from there, its denoiser now TV followed by a brightness-constancy re-solve:
   argmin_z ||z - x||^2 + CONSTANCY_STRENGTH ||B z||^2 by CG, B the residual of each frame
   against the next one carried back along the trusted flow. Steps 2-3 repeat
   `flow_iterations` times.
4. How long each GAP run is (choose_iterations): 5, 10, 20 or 40 iterations, by hold-out. On
   still scenes with noise the long runs fit the noise (a smooth still member at 2 % noise:
   +0.5 dB over upsampling at 5, -4.2 at 40); panning scenes need them (+4.9 at 40, +1.6 at 5).
   A fifth candidate: the 40-iteration pipeline followed by GAP rounds with the non-local
   low-rank prior (NONLOCAL), kept where it predicts the held-out tenth better. Given
   recon.noise_sigma, the length is instead the discrepancy principle's
   (engine.systems.p2c2_discrepancy), the hold-out choosing only whether the non-local
   rounds (then noise-aware) or the panning image follow.
5. One image panning at one velocity (engine.systems.p2c2_translation), its velocity searched
   on the hold-out's kept measurements: it replaces the pipeline where it predicts the
   held-out tenth better (p2c2_translation.translation_verdict).
Measured at T = 8, s = 2 on 64x64 scenes (scenes.zoo, 18 members of the sample of seed 100):
+0.28 to +10.03 dB over the upsampled naive reading, median +1.91 (+0.28 to +4.85, median +1.51
before the panning candidate, which now replaces the pipeline on all six panning members:
+3.08 to +10.03; +0.15 / +0.79 without the non-local candidate; -4.25 / +0.71 with 40
iterations always). The issue's goal (+2 dB over upsampling) is reached on every panning
member and on some still textured ones, not on all; a searched capture takes 7-10 s at 64x64
on 2 cores, an unsearched one about 3 s.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from api_schemas import JobSpec
from engine.auto.holdout import (
    HELD_OUT_FRACTION,
    choose_over_default,
    held_out_split,
)
from engine.flow import CONSISTENCY_PX, consistent_flow
from engine.mask_drift import resolve_mask_offset
from engine.measurement_validity import data_terms_of, excluded_warnings
from engine.operators.p2c2 import P2C2, GlobalTranslation
from engine.solvers.common import relative_misfit
from engine.solvers.driver import ProgressCallback, Trace
from engine.solvers.gap import gap_denoise
from engine.solvers.gap_nonlocal import gap_nonlocal_lowrank
from engine.systems import p2c2_discrepancy as discrepancy
from engine.systems import p2c2_translation as translation
from engine.systems.coded_exposure_quality import BALANCED
from engine.systems.common import SystemOutcome, data_scale

TV_WEIGHT, TV_INNER, GAP_ITERATIONS = 0.3, 5, 40
# The first pass: GAP with 3-D TV (couples the sub-frames) from the upsampled coarse level.
# Per-frame TV from GAP's usual start A^T y landed 0.8-5.8 dB *below* upsampling on the zoo
# (scenes.zoo sample seed 0, 9 members); 3-D TV from the upsampled start at weight 0.1
# (from {0.1, 0.3, 0.6, 1.0} on that sample; checked on the sample of seed 1) is the start.
TV3D_WEIGHT = 0.1
# Flow smoothness 0.2 (not flow's 0.05: coded artefacts otherwise read as motion; mean flow
# error 0.94 against 1.46 px) and constancy strength 4 (16 gained nothing more): both from
# the simulated scene.
FLOW_ALPHA, CONSTANCY_STRENGTH = 0.2, 4.0


def upsampled_level(level: np.ndarray, factor: int, frames: int) -> np.ndarray:
    """(K, T, H, W): each snapshot's coarse level (measurement / binned code sum), bilinearly
    upsampled and held for its T sub-frames: the naive reading, and GAP's starting point."""
    from scipy.ndimage import zoom

    up = np.stack([zoom(frame, factor, order=1, mode="nearest", grid_mode=True) for frame in level])
    return np.repeat(up[:, None], frames, axis=1)


def refine_along_flow(
    op: P2C2,
    y: jax.Array,
    x: jax.Array,
    denoiser: str,
    weight: float,
    iterations: int,
    terms: jax.Array | None,
    flow_iterations: int,
    progress: ProgressCallback | None,
    total: Trace,
    sequence_of: Callable[[jax.Array], jax.Array],
) -> tuple[jax.Array, list[dict]]:
    """Steps 2-3: flow on sequence_of(x) (an (N, H, W) video), then GAP again with a
    brightness-constancy denoiser along the trusted flow; `flow_iterations` times."""
    rounds = []
    for round_index in range(flow_iterations):
        if progress is not None:
            progress((round_index + 1) / (flow_iterations + 1))
        t0 = time.perf_counter()
        u, v, ok, *_ = consistent_flow(sequence_of(x), FLOW_ALPHA)
        motion = jax.block_until_ready((u, v, ok, jnp.asarray(CONSTANCY_STRENGTH, y.dtype)))
        total.solve_s += time.perf_counter() - t0  # the flow is part of the solve
        x, trace = gap_denoise(
            op,
            y,
            denoiser,
            weight,
            TV_INNER,
            iterations,
            extra=motion,
            x0=x,
            terms=terms,
        )
        total.absorb(trace)
        rounds.append({"trusted_flow_fraction": float(jnp.mean(ok))})
    return x, rounds


def linear_residual(op: P2C2, x: jax.Array, y: jax.Array, linear: np.ndarray) -> float:
    """||A x - y|| / ||y|| over the linear measurements (clipped and bad ones left out)."""
    return float(relative_misfit(op.forward(x), y, jnp.asarray(linear, y.dtype)))


@dataclass
class Capture:
    """What solve reads from a p2c2 capture before it reconstructs: the measurements on the
    internal scale, each one's data term, the mask as used (drift applied)."""

    mask: np.ndarray  # (T, H, W)
    level: np.ndarray  # (K, h, w): measurement / binned code sum, input units
    y: jax.Array  # (K, h, w) measurements / scale
    terms: np.ndarray  # (K, h, w) int8 (engine.measurement_validity)
    scale: float
    fields: dict  # for the report: data scale, drift, validity

    @property
    def data_terms(self) -> jax.Array | None:
        return None if (self.terms == 1).all() else jnp.asarray(self.terms)

    def plane_pixels(self, dy: int, dx: int, factor: int) -> tuple[np.ndarray, np.ndarray]:
        """The full-resolution rows and columns that the coarse pixels (dy::2, dx::2) sum."""
        rows = np.arange(self.mask.shape[1]).reshape(-1, factor)[dy::2].ravel()
        cols = np.arange(self.mask.shape[2]).reshape(-1, factor)[dx::2].ravel()
        return rows, cols

    def plane(self, dy: int, dx: int, factor: int) -> Capture:
        """The part of the capture that the coarse pixels (dy::2, dx::2) see: one Bayer plane's
        sensor pixels and the mask patches they sum."""
        rows, cols = self.plane_pixels(dy, dx, factor)
        return replace(
            self,
            mask=self.mask[:, rows][:, :, cols],
            level=self.level[:, dy::2, dx::2],
            y=self.y[:, dy::2, dx::2],
            terms=self.terms[:, dy::2, dx::2],
        )


def read_capture(spec: JobSpec, arrays: dict[str, np.ndarray], dtype: np.dtype) -> Capture:
    model_spec, recon = spec.model, spec.recon
    s = model_spec.spatial_factor
    mask = arrays["mask"].astype(dtype)
    meas = arrays["measurements"].astype(dtype)
    if meas.ndim == 2:
        meas = meas[None]
    op = P2C2(jnp.asarray(mask), snapshots=meas.shape[0], factor=s)
    code_sum = np.asarray(op.forward(jnp.ones(op.in_shape, dtype)))  # per low-res pixel
    observed = code_sum > 0
    terms, validity = data_terms_of(recon.saturation_level, meas, arrays.get("bad_pixels"))
    level = np.where(observed, meas / np.where(observed, code_sum, 1), 0)
    scale, scale_reason = data_scale(recon.data_scale, level, observed & (terms == 1))
    y = jnp.asarray(meas / np.asarray(scale, dtype))
    mask, drift = resolve_mask_offset(
        model_spec.mask_offset, mask, np.asarray(y), partial(P2C2, factor=s), terms
    )
    fields = {"data_scale": scale, "data_scale_reason": scale_reason, **drift, **validity}
    return Capture(mask, level, y, terms, scale, fields)


def solve(
    spec: JobSpec,
    arrays: dict[str, np.ndarray],
    dtype: np.dtype,
    progress: ProgressCallback | None = None,
) -> SystemOutcome:
    capture = read_capture(spec, arrays, dtype)
    if spec.model.bayer is not None:
        from engine.systems.p2c2_colour import solve_colour

        return solve_colour(spec, capture, progress)
    return reconstruct_mono(spec, capture, progress)


ITERATION_CHOICES = (5, 10, 20, 40)  # GAP iterations a run, searched by hold-out
# A fifth candidate of the hold-out: the 40-iteration pipeline, then GAP rounds with DeSCI's
# non-local low-rank prior (coded_exposure's balanced groups and rounds). Its noise level from
# 40/255 down to 1/255 was picked on the zoo sample of seed 100 (from starts {20, 40} and ends
# {0.5, 1, 3}/255: median +1.38 dB over upsampling against +0.79 without it, but up to 5 dB
# lost on smooth still members, which is why it is a hold-out candidate and not a step);
# checked on the recorded SCI crops (9 members) and the test sample (seed 11).
NONLOCAL = f"{GAP_ITERATIONS}+nonlocal"
NONLOCAL_SIGMA = (40 / 255, 1 / 255)


def nonlocal_rounds(
    op: P2C2,
    y: jax.Array,
    x: jax.Array,
    terms,
    total: Trace,
    progress=None,
    noise_sigma: float | None = None,
) -> jax.Array:
    """GAP with the non-local low-rank prior from x (the flow pipeline's result); given the
    noise (on y's scale) its projection weighs the data against the prior's level instead of
    fitting them exactly (engine.solvers.gap_nonlocal), as coded_exposure's does."""
    plan = BALANCED
    x, trace = gap_nonlocal_lowrank(
        op,
        y,
        x,
        *NONLOCAL_SIGMA,
        plan.rounds,
        plan.iterations_per_round,
        plan.config,
        progress=progress,
        terms=terms,
        noise_sigma=noise_sigma,
    )
    total.absorb(trace)
    return x


def nonlocal_fits(op: P2C2) -> bool:
    """The non-local prior's patches fit in a frame."""
    return min(op.mask.shape[-2:]) >= BALANCED.config.patch


def run_pipeline(
    op: P2C2,
    y: jax.Array,
    start: jax.Array,
    terms: jax.Array | None,
    iterations: int,
    weights: tuple[float, float],
    flow_iterations: int,
    total: Trace,
    progress: ProgressCallback | None = None,
) -> tuple[jax.Array, list[dict]]:
    """Steps 1-3 from `start`, each GAP run `iterations` long (weights: the first pass's
    3-D TV, the rounds' per-frame TV)."""
    k = y.shape[0]
    t, h, w = op.mask.shape
    x, trace = gap_denoise(op, y, "tv_3d", weights[0], TV_INNER, iterations, x0=start, terms=terms)
    total.absorb(trace)
    return refine_along_flow(
        op,
        y,
        x,
        "tv_per_frame_constancy",
        weights[1],
        iterations,
        terms,
        flow_iterations,
        progress,
        total,
        lambda z: z.reshape(k * t, h, w),
    )


def filled_level(level: np.ndarray, held: np.ndarray) -> np.ndarray:
    """The coarse level with the held-out pixels filled from their kept 3 x 3 neighbours, so
    that a hold-out fit's start says nothing about the measurements it is scored on."""
    from scipy.ndimage import uniform_filter

    kept = (~held).astype(level.dtype)
    total = uniform_filter(level * kept, size=(1, 3, 3), mode="nearest")
    count = uniform_filter(kept, size=(1, 3, 3), mode="nearest")
    mean = float((level * kept).sum() / max(kept.sum(), 1))
    fill = np.where(count > 0, total / np.where(count > 0, count, 1), mean)
    return np.where(held, fill, level)


def holdout_share(choices: tuple[int, ...] = ITERATION_CHOICES) -> float:
    """The hold-out fits' part of a p2c2 job's work, by GAP iterations (the final run has
    max(choices) at most): where the progress bar stands when they end."""
    return sum(choices) / (sum(choices) + max(choices))


def _share(progress: ProgressCallback | None, part: float):
    """progress for a first stage that is `part` of what is left of the job."""
    if progress is None:
        return None
    return lambda fraction: progress(part * fraction)


def _rest_of_the_bar(progress: ProgressCallback | None, done: float):
    """progress for what follows once `done` of the job is: its fractions mapped onto the rest."""
    if progress is None:
        return None
    return lambda fraction: progress(done + (1.0 - done) * fraction)


def choose_iterations(
    op: P2C2,
    capture: Capture,
    weights: tuple[float, float],
    flow_iterations: int,
    total: Trace,
    progress: ProgressCallback | None = None,
    try_panning: bool = False,
    choices: tuple[int, ...] = ITERATION_CHOICES,
    noise_sigma: float | None = None,
) -> tuple[int, dict]:
    """How long each GAP run is, by hold-out: for each of `choices` the pipeline runs
    on all but a random tenth of the linear measurements (from an upsampled level that does not
    see them), and the longest is kept unless a shorter run predicts the held-out tenth better
    beyond the noise of that score (engine.auto.holdout.choose_over_default). Accelerated
    GAP ends at an exact fit: on still and smooth scenes with noise that fit is the noise, and
    a shorter run stays nearer the upsampled start (zoo members up to 6 dB better at 5 than
    at 40), while panning scenes need the long runs. try_panning also tries one image panning
    at a searched velocity (translation_candidate) against the chosen run."""
    s = op.factor
    t = op.mask.shape[0]
    split = held_out_split(capture.y, capture.data_terms)
    level = filled_level(capture.level, split.held)
    start = jnp.asarray(upsampled_level(level, s, t) / capture.scale, capture.y.dtype)
    predictions, done, longest = {}, 0, max(choices)
    nonlocal_name = f"{longest}+nonlocal"
    for iterations in choices:
        x, _ = run_pipeline(
            op, capture.y, start, split.fit_terms, iterations, weights, flow_iterations, total
        )
        predictions[str(iterations)] = op.forward(x)
        done += iterations
        if progress is not None:  # in GAP iterations, of the hold-out's share of the job
            progress(holdout_share(choices) * done / sum(choices))
        if iterations == longest and nonlocal_fits(op):
            refined = nonlocal_rounds(
                op, capture.y, x, split.fit_terms, Trace("holdout"), noise_sigma=noise_sigma
            )
            predictions[nonlocal_name] = op.forward(refined)
        if iterations == longest and try_panning:
            if longest < GAP_ITERATIONS:  # runs short enough to keep the coded pattern's
                # ripples move the flow as much as the scene does (a smooth pan at 1 px a
                # sub-frame, runs of 2: its panning image never tried, 9 dB lost): the flow is
                # read on full runs, not a candidate themselves
                x, _ = run_pipeline(
                    op,
                    capture.y,
                    start,
                    split.fit_terms,
                    GAP_ITERATIONS,
                    weights,
                    flow_iterations,
                    total,
                )
            pan = translation_candidate(capture, op, split.held, x, total)
    choice = choose_over_default(predictions, capture.y, split, str(longest))
    chosen = int(choice.chosen) if choice.chosen.isdigit() else longest
    report = {
        "iterations": chosen,
        "nonlocal_rounds": choice.chosen == nonlocal_name,
        "iterations_scores": choice.scores,
        "iterations_reason": (
            f"auto: of {', '.join(predictions)} GAP iterations a run (the last: then "
            f"{BALANCED.rounds} rounds of GAP with the non-local low-rank prior), each "
            f"pipeline fitted to all but {split.count} randomly held-out measurements "
            f"({HELD_OUT_FRACTION:.0%}) and scored by how well it predicts them; " + choice.reason
        ),
    }
    if try_panning:
        report["global_translation"] = translation.translation_verdict(
            pan, predictions[choice.chosen], choice.chosen, capture.y, split,
            within_deg=FLOW_AGREE_DEG,
        )  # fmt: skip
        if report["global_translation"]["used"]:
            report["iterations_reason"] += "; then " + report["global_translation"]["reason"]
    return chosen, report


# The velocity found must point within this of the first pass's flow, which reads the
# direction to within ~16 degrees (p2c2_translation.compass_search) but the speed at a third
# or less: the pans the verdict kept on zoo seeds 11 and 100 were 0-10 degrees off, a still
# smooth noisy scene's wrong pan (seed 4: found (-0.19, -0.83), -11 dB) 47; checked on seed
# 400 (its seven pans 0.3-5.4 degrees)
FLOW_AGREE_DEG = 30.0


def translation_operator(capture: Capture, op: P2C2, velocity, keep=None) -> GlobalTranslation:
    """One image moving at `velocity` through this capture's P2C2; `keep` (None: the linear
    measurements) says which measurements it fits."""
    k = capture.y.shape[0]
    linear = jnp.asarray(capture.terms == 1, capture.y.dtype)
    return GlobalTranslation(
        op.mask,
        linear if keep is None else keep,
        velocity,
        snapshots=k,
        factor=op.factor,
        pad=translation.canvas_pad(k * op.mask.shape[0]),
    )


def translation_candidate(
    capture: Capture, op: P2C2, held: np.ndarray, first: jax.Array, total: Trace
) -> dict:
    """engine.systems.p2c2_translation's candidate on this hold-out split: the velocity
    searched from the flow of `first` (the flow pipeline's hold-out fit) on a tenth of its own
    (searched_candidate), its prediction, and what the report says of it."""
    _, h, w = op.mask.shape
    guess = translation.flow_velocity(first.reshape(-1, h, w), FLOW_ALPHA)
    read = float(np.hypot(*guess))
    if read < translation.MIN_FLOW_PX:
        return {
            "tried": False,
            "flow_guess_px": [float(v) for v in guess],
            "reason": f"not tried: the first pass's median flow is {read:.3f} px a sub-frame, "
            f"below {translation.MIN_FLOW_PX:g} (no panning to read)",
        }
    start = float(np.mean(capture.level)) / capture.scale
    # searched on a tenth of its own, so the verdict's tenth judges a velocity not picked on
    # it (zoo seed 400's slow noisy pan: (-0.14, 0.74) found for (-0.2, 0.35) px, picked and
    # judged on one tenth, won its verdict and lost 4.0 dB to upsampling)
    return translation.searched_candidate(
        lambda v, keep: translation_operator(capture, op, v, keep),
        capture.y,
        held,
        np.asarray(capture.terms == 1),
        start,
        guess,
        total,
        translation.SEARCH_ITERATIONS,
    )


def reconstruct_translation(spec: JobSpec, capture: Capture, choice: dict) -> SystemOutcome:
    """The global-translation candidate fitted to every linear measurement: its video."""
    k = capture.y.shape[0]
    t, h, w = capture.mask.shape
    dtype = capture.mask.dtype
    op = P2C2(jnp.asarray(capture.mask), snapshots=k, factor=spec.model.spatial_factor)
    pan = choice["global_translation"]
    panning = translation_operator(capture, op, np.asarray(pan["velocity_px"]))
    start = float(np.mean(capture.level)) / capture.scale
    x0, trace = translation.fit(
        panning,
        capture.y,
        pan["final_weight"],
        start,
        translation.FISTA_ITERATIONS,
        pan["final_penalty"],
    )
    x = panning.video(x0)
    prior = "TV" if pan["final_penalty"] == "tv" else "a quadratic smoothness penalty"
    trace.stop_reason = (
        f"one image panning at {pan['velocity_px']} px a sub-frame (chosen by hold-out), "
        f"{prior} on it, FISTA, {trace.iterations} iterations"
    )
    model = {
        "system": "p2c2",
        "spatial_factor": op.factor,
        "snapshots": k,
        "frames_per_snapshot": t,
        "prior": f"one image moving at a constant velocity, {prior} on it",
        "prior_reason": "one image panning at one velocity predicted the held-out "
        "measurements better than the flow pipeline (global_translation)",
        "weight": pan["final_weight"],
        **choice,
        "flow_rounds": [],
        **capture.fields,
    }
    x_out = np.asarray(x).reshape(k * t, h, w) * np.asarray(capture.scale, dtype)
    return SystemOutcome(
        x=x_out,
        trace=trace,
        residual=linear_residual(op, x, capture.y, capture.terms == 1),
        model=model,
        warnings=excluded_warnings(capture.fields),
    )


def discrepancy_run(
    op: P2C2,
    capture: Capture,
    start: jax.Array,
    weights: tuple[float, float],
    flow_iterations: int,
    total: Trace,
    sigma: float,
) -> tuple[dict, tuple[jax.Array, list[dict]]]:
    """Given the noise (sigma, on y's scale), the pipeline's run length by the discrepancy
    principle (engine.systems.p2c2_discrepancy), each length run from `start` on every linear
    measurement: the report, and that length's run_pipeline result (the final video where
    neither the non-local rounds nor the panning image follow)."""
    linear = capture.terms == 1
    target = discrepancy.noise_target(capture.y, linear, sigma)
    runs: dict[int, tuple[jax.Array, list[dict]]] = {}

    def residual_after(length: int) -> float:
        runs[length] = run_pipeline(
            op, capture.y, start, capture.data_terms, length, weights, flow_iterations, total
        )
        return linear_residual(op, runs[length][0], capture.y, linear)

    length, measured = discrepancy.discrepancy_length(residual_after, target)
    report = {
        "iterations": length,
        "noise_sigma": float(sigma * capture.scale),
        "target_relative_residual": target,
        "relative_residuals": {str(n): r for n, r in sorted(measured.items())},
        "reason": discrepancy.discrepancy_reason(length, target, measured),
    }
    return report, runs[length]


NO_PANNING_WITH_WEIGHT = (
    "not tried: recon.weight is the flow pipeline's GAP-TV weight, and one panning image "
    "takes a TV weight of its own"
)


def reconstruct_mono(
    spec: JobSpec,
    capture: Capture,
    progress: ProgressCallback | None,
    iterations_chosen: dict | None = None,
) -> SystemOutcome:
    """The mono pipeline; `iterations_chosen` (a report from choose_iterations on another part
    of the same capture, as colour's first Bayer plane) skips the choice here."""
    model_spec, recon = spec.model, spec.recon
    s = model_spec.spatial_factor
    y, data_terms = capture.y, capture.data_terms
    k = y.shape[0]
    t, h, w = capture.mask.shape
    dtype = capture.mask.dtype
    op = P2C2(jnp.asarray(capture.mask), snapshots=k, factor=s)
    weight = TV_WEIGHT if recon.weight is None else recon.weight
    first_weight = TV3D_WEIGHT if recon.weight is None else recon.weight
    weights = (first_weight, weight)
    flow_iterations = model_spec.flow_iterations
    # on y's scale; 0 (inert) and None: noise-free, the runs' length by hold-out alone
    noise_sigma = float(recon.noise_sigma) / capture.scale if recon.noise_sigma else None

    start = upsampled_level(capture.level, s, t) / np.asarray(capture.scale, dtype)
    start = jnp.asarray(start, dtype)
    pipeline_run = None  # (x, flow rounds) of a run already made at the chosen length

    total = Trace(solver="p2c2_gap_tv3d_then_flow")
    if recon.max_iter is not None:
        iterations = recon.max_iter
        choice = {"iterations": iterations, "iterations_reason": "given by recon.max_iter"}
    elif iterations_chosen is not None:
        iterations, choice = iterations_chosen["iterations"], iterations_chosen
    else:
        # a given weight is the pipeline's GAP-TV weight, in its units: the panning image's
        # TV weight is another, so with one given the candidate is not tried (and says so)
        panning = recon.weight is None
        choices, found = ITERATION_CHOICES, None
        if noise_sigma:
            found, pipeline_run = discrepancy_run(
                op, capture, start, weights, flow_iterations, total, noise_sigma
            )
            choices = (found["iterations"],)
        iterations, choice = choose_iterations(
            op,
            capture,
            weights,
            flow_iterations,
            total,
            progress,
            panning,
            choices,
            noise_sigma,
        )
        if found is not None:
            choice["discrepancy"] = found
            choice["iterations_reason"] = found["reason"] + "; then " + choice["iterations_reason"]
        if not panning:
            choice["global_translation"] = {
                "used": False,
                "tried": False,
                "reason": NO_PANNING_WITH_WEIGHT,
            }
        progress = _rest_of_the_bar(progress, holdout_share(choices))
    if choice.get("global_translation", {}).get("used"):
        # chosen here, or on another part of the capture (a colour sensor's first plane)
        outcome = reconstruct_translation(spec, capture, choice)
        outcome.trace.solve_s += total.solve_s  # the hold-out's fits are the solve's too
        if progress is not None:
            progress(1.0)
        return outcome
    with_nonlocal = bool(choice.get("nonlocal_rounds")) and nonlocal_fits(op)
    if pipeline_run is not None:  # the discrepancy's search ran this very pipeline already
        x, rounds = pipeline_run
    else:
        x, rounds = run_pipeline(
            op,
            y,
            start,
            data_terms,
            iterations,
            weights,
            flow_iterations,
            total,
            _share(progress, 0.5) if with_nonlocal else progress,
        )
    total.stop_reason = (
        f"GAP-TV (3-D) from the upsampled level, then {flow_iterations} "
        "brightness-constancy GAP runs "
        f"of {iterations} iterations"
    )
    if with_nonlocal:
        rest = None if progress is None else (lambda f: progress(0.5 + 0.5 * f))
        x = nonlocal_rounds(op, y, x, data_terms, total, rest, noise_sigma)
        total.stop_reason += f", then {BALANCED.rounds} rounds of the non-local low-rank prior"
    if progress is not None:
        progress(1.0)
    model = {
        "system": "p2c2",
        "spatial_factor": s,
        "snapshots": k,
        "frames_per_snapshot": t,
        "prior": "tv_3d from the upsampled coarse level, then tv_per_frame + brightness "
        "constancy along the flow",
        "constancy_strength": CONSTANCY_STRENGTH,
        "flow_alpha": FLOW_ALPHA,
        "prior_reason": "3-D TV from the upsampled level starts the loop: per-frame TV from "
        "A^T y, and DCT/Haar sparsity, measured below upsampling on the scene zoo",
        "weight": float(weight),
        **choice,
        "flow": f"pyramidal Horn-Schunck, forward/backward consistency < {CONSISTENCY_PX} px",
        "flow_rounds": rounds,
        **capture.fields,
    }
    x_out = np.asarray(x).reshape(k * t, h, w) * np.asarray(capture.scale, dtype)
    return SystemOutcome(
        x=x_out,
        trace=total,
        residual=linear_residual(op, x, y, capture.terms == 1),
        model=model,
        warnings=excluded_warnings(capture.fields),
    )
