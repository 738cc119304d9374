"""flexible_voxels (Gupta et al.): one capture, every space-time trade-off.

Each b x b block fires its K = b*b pixels in K sub-intervals of the frame. For every temporal
factor r dividing K the capture is rebinned into r frames per frame, each from the K/r pixels
per block that fired in that bin, filled in by normalised convolution (and keeping each
measured pixel exactly). Then the motion-aware merge picks, per pixel, the interpretation that
predicts its neighbourhood best: each measured pixel is left out and predicted from the other
pixels of its bin (the same normalised convolution); that error holds both costs of an
interpretation (the spatial interpolation of a sparse bin, and the motion inside a long bin),
so it needs no flow and works within one frame. The left-out error overstates the error of an
interpretation by the share 1/r of sub-frames where the pixel is measured, not interpolated;
the score is the error times (1 - BIAS/r), averaged over a 2b x 2b window, with a smaller BIAS
in a frame that shows the firing order's motion signature (motion_evidence). With two or more
frames, pixels whose same-bin samples did not change from frame to frame are static and read at
full resolution. (Before, motion came only from flow between frames: at F = 1 every pixel was
taken as static, up to 19 dB below the fastest interpretation on a translating scene.)
The merge is then refined by GAP with the non-local low-rank prior (flexible_voxels_refine),
unless recon.quality is fast: the merge alone lost to the better single interpretation on half
of the zoo's moving members. A region read faster than r = 1 but smaller than a block is
read at r = 1 (_without_specks). Then one panning image (flexible_voxels_panning: the whole
scene one image at one velocity, every pixel a sample of it) replaces the refined merge where
it travels 2 px or more and predicts a held-out tenth of the pixels better by MARGIN_SE
standard errors (none where its velocity agrees with the fastest interpretation's flow).
Given recon.noise_sigma, the pixels read still at full resolution are TV-denoised where SURE
says it pays (flexible_voxels_still); without it a still capture comes back equal to its
full-resolution reading. Zoo seed 100 (18 members, F = 1), gain over the better of the
full-resolution and fastest readings: 0.00 / +3.60 / +15.73 min / median / max (-0.54 /
+1.35 / +7.17 before the panning candidate and the specks; it replaces the merge on five of
six pans, +3.29, +8.98, +15.73, +12.03, +5.81 where the merge had +1.47, +5.29, +0.13, +1.22,
+1.87), a capture 1.7-3.5 s on 2 cores (the search is 18-20 fits); seed 11 (9): 0.00 / +3.79
(-0.91 / +1.30 while a merge that read 95 % still was not searched); seed 23 (18): 0.00 /
+4.64 / +11.88 (-1.50 / +4.64 / +11.88 before the specks).
"""

from __future__ import annotations

import math
import time

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.signal import convolve2d

from api_schemas import JobSpec
from engine.auto.holdout import held_out_split
from engine.operators.flexible_voxels import FlexibleVoxelSampling, multiresolution_order
from engine.solvers.common import relative_misfit
from engine.solvers.driver import ProgressCallback, Trace
from engine.systems import flexible_voxels_panning as panning
from engine.systems.common import SystemOutcome
from engine.systems.flexible_voxels_refine import merge_alone, pinned_pixels, refine
from engine.systems.flexible_voxels_still import denoise_still
from engine.systems.p2c2_translation import translation_verdict

# Fitted on a zoo sample at F = 1 (scenes.zoo, seed 100: 9 members, natural / shapes / smooth,
# translating, object, static; 0-2 % noise) from {0, 0.5, 0.75} and windows {b, 2b, 3b};
# checked at F = 2 on the sample of seed 7 and in tests/engine/test_zoo.py.
LEFT_OUT_BIAS = 0.5
# A frame whose full-resolution reading carries the firing order's motion signature (z-score
# above MOTION_Z, motion_evidence) takes the smaller bias: the larger one kept a moving recorded
# video at r = 1 over 20-30 % of its pixels (the recorded SCI crops' merge 1-3 dB below the
# fastest interpretation). MOTION_Z is above every still member of the zoo samples of seeds
# 1-29 (174 still captures, the largest 3.76); MOVING_BIAS from {0, 0.25} on the sample of seed
# 100 (18 members) and the recorded crops (9); checked on seed 11 at F = 1 and seed 7 at F = 2.
MOTION_Z = 4.0
MOVING_BIAS = 0.25
CHANGE_THRESHOLD = 0.02  # of the capture's range: a same-pixel change below this is no motion
MERGE_SHARE = 0.2  # of the job's progress; the refinement (flexible_voxels_refine) the rest
HOLDOUT_END = 0.6  # the hold-out's merge, refinement and panning search end here when they run
NO_PANNING_WHEN_FAST = (
    "not tried: recon.quality fast is the merge alone (the panning candidate's search is "
    "a dozen fits or more)"
)


def _divisors(k: int) -> list[int]:
    return [r for r in range(1, k + 1) if k % r == 0]


def _tent(radius: int, dtype) -> jnp.ndarray:
    t = 1.0 - np.abs(np.arange(-radius, radius + 1)) / (radius + 1)
    return jnp.asarray(np.outer(t, t), dtype)


def interpretation(
    op: FlexibleVoxelSampling, y: jnp.ndarray, r: int, keep: jnp.ndarray | None = None
) -> jnp.ndarray:
    """The capture read as r frames per frame, expanded back to K sub-frames: (F*K, H, W).
    keep (F, H, W; None: all) marks the pixels it may read: the others are filled too."""
    k = op.k
    length = k // r
    bins = op.subinterval // length  # (H, W): the bin each pixel fired in
    kernel = _tent(max(1, math.ceil(math.sqrt(r))), y.dtype)
    kept = jnp.ones_like(y) if keep is None else jnp.asarray(keep, y.dtype)
    frames = []
    for q in range(r):
        fired = (bins == q).astype(y.dtype) * kept

        def fill(frame, fired):
            num = convolve2d(frame * fired, kernel, mode="same")
            den = convolve2d(fired, kernel, mode="same")
            filled = num / jnp.maximum(den, jnp.finfo(y.dtype).tiny)
            return jnp.where(fired > 0, frame, filled)  # measured pixels stay exact

        frames.append(jax.vmap(fill)(y, fired))  # (F, H, W) for bin q
    stacked = jnp.stack(frames, axis=1)  # (F, r, H, W)
    return jnp.repeat(stacked, length, axis=1).reshape(op.in_shape)


def left_out_error(
    op: FlexibleVoxelSampling, y: jnp.ndarray, r: int, keep: jnp.ndarray | None = None
) -> jnp.ndarray:
    """(F, H, W): each pixel's squared error when it is predicted, as interpretation r fills
    a pixel it did not measure, from the other pixels that fired in its bin (those of keep;
    the others' error is zero)."""
    length = op.k // r
    bins = op.subinterval // length
    kernel = _tent(max(1, math.ceil(math.sqrt(r))), y.dtype)
    centre = kernel[kernel.shape[0] // 2, kernel.shape[1] // 2]
    kept = jnp.ones_like(y) if keep is None else jnp.asarray(keep, y.dtype)
    error = jnp.zeros_like(y)
    for q in range(r):
        fired = (bins == q).astype(y.dtype) * kept

        def predict(frame, fired):
            num = convolve2d(frame * fired, kernel, mode="same") - frame * fired * centre
            den = convolve2d(fired, kernel, mode="same") - fired * centre
            return num / jnp.maximum(den, jnp.finfo(y.dtype).tiny)

        error = error + fired * (jax.vmap(predict)(y, fired) - y) ** 2
    return error


def motion_evidence(op: FlexibleVoxelSampling, meas: np.ndarray) -> np.ndarray:
    """(F,): a z-score per frame that it holds motion, from the firing order's signature in
    its full-resolution reading. Left out and predicted from its eight neighbours, a pixel of a
    still scene misses by its texture alone, whatever the times its neighbours fired; in a
    moving scene the miss grows with how far apart in time they fired. The score is the
    correlation over the frame between the squared miss and that spread of firing times, times
    the square root of the number of pixels."""
    from scipy.ndimage import convolve

    t = np.asarray(op.subinterval, np.float64)
    kernel = np.outer([0.5, 1.0, 0.5], [0.5, 1.0, 0.5])
    kernel[1, 1] = 0.0
    weight = convolve(np.ones_like(t), kernel, mode="mirror")
    spread = (
        convolve(t**2, kernel, mode="mirror") - 2 * t * convolve(t, kernel, mode="mirror")
    ) / weight + t**2  # the weighted mean squared difference of firing times to neighbours
    scores = []
    for frame in np.asarray(meas, np.float64):
        miss = (frame - convolve(frame, kernel, mode="mirror") / weight) ** 2
        if np.ptp(miss) == 0 or np.ptp(spread) == 0:
            scores.append(0.0)
            continue
        scores.append(float(np.corrcoef(miss.ravel(), spread.ravel())[0, 1]) * np.sqrt(t.size))
    return np.asarray(scores)


def _unchanged(fastest: jnp.ndarray, block: int) -> np.ndarray:
    """(F, H, W) True where the same pixels saw the same value in consecutive frames (within
    CHANGE_THRESHOLD of the range), a block around included: nothing moved there. A single
    frame has no such evidence: all False."""
    frames = fastest.shape[0]
    if frames < 2:
        return np.zeros((frames, *fastest.shape[2:]), bool)
    from scipy.ndimage import maximum_filter

    span = jnp.maximum(jnp.max(fastest) - jnp.min(fastest), jnp.finfo(fastest.dtype).tiny)
    changed = np.asarray(jnp.any(jnp.abs(fastest[1:] - fastest[:-1]) > CHANGE_THRESHOLD * span, 1))
    changed = np.concatenate([changed, changed[-1:]], axis=0) | np.concatenate(
        [changed[:1], changed], axis=0
    )
    return ~maximum_filter(changed, size=(1, block, block))


def _without_specks(choice: np.ndarray, smallest: int) -> np.ndarray:
    """choice (F, H, W) with every 8-connected region read faster than r = 1 of fewer than
    `smallest` pixels read at r = 1."""
    from scipy.ndimage import label

    out = choice.copy()
    for frame in range(choice.shape[0]):
        regions, _ = label(choice[frame] > 1, structure=np.ones((3, 3), bool))
        sizes = np.bincount(regions.ravel())
        speck = (sizes < smallest)[regions] & (regions > 0)
        out[frame][speck] = 1
    return out


def merge(
    op: FlexibleVoxelSampling, y: jnp.ndarray, moving: np.ndarray, keep: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, dict[int, jnp.ndarray]]:
    """The motion-aware merge of the capture's pixels in keep (F, H, W; None: all), frames
    `moving` (F,) taking MOVING_BIAS: (the interpretation chosen per pixel (F, H, W), the
    merged video (F*K, H, W), every interpretation's video by r)."""
    from scipy.ndimage import uniform_filter

    k, b = op.k, op.block
    frames, height, width = op.out_shape
    factors = _divisors(k)
    videos = {r: interpretation(op, y, r, keep) for r in factors}
    window = 2 * b
    bias = np.where(moving, MOVING_BIAS, LEFT_OUT_BIAS)[:, None, None]
    scores = np.stack(
        [
            uniform_filter(np.asarray(left_out_error(op, y, r, keep)), size=(1, window, window))
            * (1 - bias / r)
            for r in factors
        ]
    )
    choice = np.asarray(factors)[np.argmin(scores, axis=0)]
    choice = np.where(_unchanged(videos[k].reshape(frames, k, height, width), b), 1, choice)
    # A region read faster than r = 1 that is smaller than a block holds under one sample of
    # each of the fastest interpretation's bins: on a still scene the left-out scores pick a
    # few such specks on texture, and the refinement around them lost up to 1.5 dB to the
    # full-resolution reading (zoo seeds 100, 23, 40, 42); read at r = 1 they lose nothing
    # there, cost moving members of seeds 100, 11 and 23 at most 0.03 dB but for seed 11's
    # slow noisy pan (-0.80 -> -0.91), and forgo the 0.01-0.16 dB some stills had gained
    choice = _without_specks(choice, b * b)
    stack = np.stack([np.asarray(videos[r]).reshape(frames, k, height, width) for r in factors])
    index = np.searchsorted(factors, choice)  # (F, H, W) into factors
    merged = np.take_along_axis(stack, index[None, :, None], axis=0)[0].reshape(op.in_shape)
    return choice, merged, videos


def _stage(progress: ProgressCallback | None, start: float, end: float):
    """A progress callback for a stage that runs from `start` to `end` of the job."""
    if progress is None:
        return None
    return lambda fraction: progress(start + (end - start) * fraction)


def panning_verdict(
    op: FlexibleVoxelSampling,
    meas: np.ndarray,
    moving: np.ndarray,
    total: Trace,
    progress: ProgressCallback | None,
) -> dict:
    """Whether one panning image (flexible_voxels_panning) replaces the refined merge: both
    fitted to all but a held-out tenth of the pixels, the candidate kept where it predicts
    them better (p2c2_translation.translation_verdict); the report of it."""
    peak = float(np.max(np.abs(meas)))
    if peak == 0:
        return {"used": False, "tried": False, "reason": "not tried: an all-zero capture"}
    y = jnp.asarray(meas / peak, op.dtype)
    split = held_out_split(y)
    keep = ~split.held
    choice, merged, videos = merge(op, y, moving, keep)
    pan = panning.candidate(op, y, split, videos[op.k], total)
    if panning.hardly_moves(pan):
        return panning.still_refusal(pan)  # refused whatever the verdict: not worth a refinement
    if progress is not None:
        progress(0.5)
    refined, _, _ = refine(op, np.asarray(y), merged, choice, None, keep)
    margin, margin_reason = panning.verdict_margin(pan)
    verdict = translation_verdict(
        pan, op.forward(jnp.asarray(refined, op.dtype)), "the refined merge", y, split, margin
    )
    return {**verdict, "margin_se": margin, "margin_reason": margin_reason}


NO_STILL_PIXELS_WHEN_PANNING = "one panning image replaced the merge: no pixel is read still"
NO_STILL_DENOISE = (
    "recon.noise_sigma not given: the still pixels keep their reading (one sample a pixel "
    "cannot tell the noise from the scene; give the sensor's noise level to denoise them)"
)


def solve(
    spec: JobSpec,
    arrays: dict[str, np.ndarray],
    dtype: np.dtype,
    progress: ProgressCallback | None = None,
) -> SystemOutcome:
    t0 = time.perf_counter()
    model_spec = spec.model
    b = model_spec.block
    order = (
        multiresolution_order(b)
        if model_spec.firing_order is None
        else np.asarray(model_spec.firing_order)
    )
    meas = arrays["measurements"].astype(dtype)
    if meas.ndim == 2:
        meas = meas[None]
    frames, height, width = meas.shape
    op = FlexibleVoxelSampling(order, frames, height, width, dtype)
    k = op.k
    y = jnp.asarray(meas)

    factors = _divisors(k)
    evidence = motion_evidence(op, meas)
    moving = evidence > MOTION_Z
    choice, merged, videos = merge(op, y, moving)
    if progress is not None:
        progress(MERGE_SHARE)
    trace = Trace(
        solver="rebin_and_motion_aware_merge",
        iterations=0,
        stop_reason="direct: rebinning and a per-pixel choice, no iterations",
        solve_s=time.perf_counter() - t0,
    )

    if spec.recon.quality == "fast":
        x, refined = merged, merge_alone("recon.quality fast: the motion-aware merge alone")
        refined["panning"] = {"used": False, "tried": False, "reason": NO_PANNING_WHEN_FAST}
    else:
        pan = panning_verdict(op, meas, moving, trace, _stage(progress, MERGE_SHARE, HOLDOUT_END))
        if pan["used"]:
            peak = float(np.max(np.abs(meas)))
            video, part = panning.reconstruct(op, jnp.asarray(meas / peak, dtype), pan)
            x = video * np.asarray(peak, dtype)
            refined = {
                "refinement": "panning_image",
                "refinement_reason": pan["reason"],
                "panning": pan,
            }
        else:
            stage = _stage(progress, HOLDOUT_END if pan["tried"] else MERGE_SHARE, 1.0)
            x, part, refined = refine(op, meas, merged, choice, stage)
            refined["panning"] = pan
        if part is not None:
            part.absorb(trace, earlier=True)
            part.stop_reason = f"the merge, then {part.stop_reason}"
            trace = part
    sigma = spec.recon.noise_sigma
    if sigma is None:
        refined["still_denoise"] = {"used": False, "reason": NO_STILL_DENOISE}
    elif refined.get("refinement") == "panning_image":
        refined["still_denoise"] = {"used": False, "reason": NO_STILL_PIXELS_WHEN_PANNING}
    else:
        pinned, value = pinned_pixels(choice, np.asarray(merged), k)
        x, refined["still_denoise"] = denoise_still(np.asarray(x), pinned, value, float(sigma))
    if progress is not None:
        progress(1.0)

    residual = float(relative_misfit(op.forward(jnp.asarray(x)), y))
    shares = {str(r): float(np.mean(choice == r)) for r in factors}
    model = {
        "system": "flexible_voxels",
        "block": b,
        "subintervals_per_frame": k,
        "firing_order": order.tolist(),
        "firing_order_reason": "given"
        if model_spec.firing_order is not None
        else "default multi-resolution (ordered-dither) order",
        "interpretations": factors,
        "share_of_pixels_per_interpretation": shares,
        "motion_evidence": [round(float(z), 2) for z in evidence],
        "merge_reason": "per pixel, the interpretation r that best predicts left-out pixels "
        f"of its own bins over a {2 * b}x{2 * b} window (error times (1 - bias/r): a "
        f"measured pixel is exact in 1/r of its sub-frames; bias {MOVING_BIAS:g} in frames "
        f"whose motion evidence is above {MOTION_Z:g}, "
        + ", ".join(
            f"frame {i}: {'moving' if m else 'no sign of motion'}" for i, m in enumerate(moving)
        )
        + f", {LEFT_OUT_BIAS:g} elsewhere)"
        + (
            f"; pixels whose same-bin samples changed by under {CHANGE_THRESHOLD:g} of the "
            "range between frames are static (r = 1)"
            if frames > 1
            else ""
        )
        + f"; a region read faster than r = 1 of under {k} pixels (one block) is read at r = 1",
        **refined,
    }
    extras = {"interpretation_map": choice.astype(np.int32), "merge": merged}
    for r in factors:
        extras[f"interpretation_r{r}"] = np.asarray(videos[r])
    return SystemOutcome(
        x=x,
        trace=trace,
        residual=residual,
        model=model,
        extras=extras,
    )
