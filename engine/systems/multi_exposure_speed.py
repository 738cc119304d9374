"""multi_exposure with blur_lengths_px "estimate": the speed, once the joint residual has
placed it (multi_exposure._estimate) and the boxes' centres have been found.

Two readings of the speed, each with the boxes' centres held where they were found:

- left_out_speed, over the whole range (0 to max_blur_px for the longest frame): the speed
  whose l2 fit to the other frames, at its own best weight, best predicts each frame left out.
  Its fit has a prior, so a smooth field's blur, which its frames barely show against their
  noise, still moves the score: on zoo seeds 100, 11 and 41 (45 members, bench
  multi_exposure_estimate) it read every member's 5 px box at 4.0-5.1 (one slow noisy pan
  along the photograph's grain at 12.5), where the joint residual had read registered smooth
  fields at 1-2 px and lost 2-11 dB. It reads a few % short on most (the left-out score of
  blurred frames under-regularises, and the speed with it).
- cross_blur_speed, within CROSS_SPAN of that reading: the speed where each pair of frames,
  each blurred by the other's box, agree best, each pair's disagreement divided by its
  noise's expectation (multi_exposure_offsets.cross_blur_disagreement). Unbiased where the
  frames show their blur (within 1 % on the photographs and shapes), but where they barely do
  its curve is flat or has a second basin at zero blur (the noise's estimate a few % high
  outweighs the blur); so it only refines, and where its least lies at the span's edge it
  has found no minimum of its own and the left-out reading stands.

With direction_deg null, the joint residual's direction (0.75 deg apart at its finest) is then
refined the same way (cross_blur_direction): bench model_based's 30 deg read 29.25 on every
row before (one 3-frame row 1.3 dB short of the given lengths), 29.6-30.75 after.

The left-out search needs a joint fit to predict each frame from: with two frames each was
predicted by the other alone and read 9 px boxes as 7.4 (bench model_based); with two frames
only the cross-blur refinement runs, around the joint residual's speed.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from engine import deblur
from engine.auto import estimate_noise_mad
from engine.operators.multi_exposure import box_otf
from engine.systems.multi_exposure_folds import PAD_SLACK_PX, scored_margin
from engine.systems.multi_exposure_offsets import cross_blur_disagreement

# The left-out search: multi_exposure._estimate's grid (41 speeds over the range, then 3 passes
# of 5 around the best at half the step each time). The cross-blur refinement: 21 speeds over
# +-CROSS_SPAN of the left-out reading, then the same passes. CROSS_SPAN: set once, above the
# left-out reading's largest error on zoo seed 100 (4.0 for 5 px, 20 %), and not tuned (seeds
# 11 and 41 ran with it the first time).
LEFT_OUT_STEPS, CROSS_STEPS, SPEED_PASSES = 41, 21, 3
CROSS_SPAN = 0.25
# With the direction searched, the joint residual's is refined by the cross-blur disagreement:
# its last grid step (multi_exposure.DIRECTION_STEP_DEG / 8 = 0.75 deg) either side twice over,
# at a quarter of that. Set once, not tuned.
DIRECTION_SPAN_DEG, DIRECTION_STEP_DEG = 1.5, 0.1875


def frame_noise(frames) -> np.ndarray:
    """Each frame's noise sigma (MAD of its finest wavelet band), floored at 1e-3 of the
    largest so that no pair's expected noise is zero; all ones where no frame shows any."""
    sigma = np.array([float(estimate_noise_mad(np.asarray(f))) for f in frames])
    if not np.max(sigma) > 0:
        return np.ones(len(sigma))
    return np.maximum(sigma, 1e-3 * float(np.max(sigma)))


def cross_blur_speed(
    frames, exposures, direction: float, offsets, max_blur_px: float, dtype, around: float
) -> tuple[list[float], dict]:
    """The lengths (speed x exposures) where the pairs' cross-blur disagreement, each pair's
    divided by its noise's expectation (multi_exposure_offsets.cross_blur_disagreement), is
    least, the boxes' centres held at `offsets`; the report."""
    exposures = np.asarray(exposures, float)
    offsets = np.asarray(offsets, float)
    sigma = frame_noise(frames)
    top = max_blur_px / exposures.max()
    reach = int(np.ceil(max_blur_px / 2 + np.max(np.abs(offsets))))
    disagreement = cross_blur_disagreement(frames, reach + PAD_SLACK_PX, dtype, noise=sigma)
    angle, held = jnp.asarray(direction, dtype), jnp.asarray(offsets, dtype)

    def score(speed: float) -> float:
        value = float(disagreement(jnp.asarray(speed * exposures, dtype), held, angle))
        return value if np.isfinite(value) else np.inf

    low, high = around * (1 - CROSS_SPAN), min(around * (1 + CROSS_SPAN), top)
    speeds = np.linspace(low, high, CROSS_STEPS)
    curve = {float(v): score(v) for v in speeds}
    interior = low < min(curve, key=curve.get) < high
    speed = _refined(curve, score, speeds[1] - speeds[0]) if interior else around
    lengths = [float(v) for v in speed * exposures]
    report = {
        "used": bool(interior),
        "blur_lengths_px": lengths,
        "frame_noise": [float(v) for v in sigma],
        "disagreement_by_speed": [[round(k, 4), v] for k, v in sorted(curve.items())],
    }
    if not interior:
        return lengths, report | {
            "reason": f"the cross-blur disagreement falls to the edge of +-{CROSS_SPAN:.0%} "
            "around the left-out speed: no minimum of its own there, the left-out speed kept"
        }
    return lengths, report | {
        "reason": "the speed where each pair of frames, each blurred by the other's box, "
        f"agree best (within +-{CROSS_SPAN:.0%} of the left-out speed), each pair's "
        "disagreement divided by what its noise alone would give"
    }


def cross_blur_direction(
    frames, lengths, direction: float, offsets, max_blur_px: float, dtype
) -> tuple[float, dict]:
    """The direction within +-DIRECTION_SPAN_DEG of `direction` (DIRECTION_STEP_DEG apart)
    where the pairs' cross-blur disagreement, noise divided out, is least, the lengths and
    the boxes' centres held; the report."""
    offsets = np.asarray(offsets, float)
    reach = int(np.ceil(max_blur_px / 2 + np.max(np.abs(offsets))))
    disagreement = cross_blur_disagreement(
        frames, reach + PAD_SLACK_PX, dtype, noise=frame_noise(frames)
    )
    boxes, held = jnp.asarray(lengths, dtype), jnp.asarray(offsets, dtype)
    steps = round(2 * DIRECTION_SPAN_DEG / DIRECTION_STEP_DEG) + 1
    angles = direction + np.linspace(-DIRECTION_SPAN_DEG, DIRECTION_SPAN_DEG, steps)
    curve = {float(a): float(disagreement(boxes, held, jnp.asarray(a, dtype))) for a in angles}
    best = min(curve, key=lambda a: curve[a] if np.isfinite(curve[a]) else np.inf)
    return best % 180.0, {
        "from_deg": float(direction),
        "direction_deg": best % 180.0,
        "disagreement_by_direction": [[round(a, 3), v] for a, v in curve.items()],
        "reason": "the direction where each pair of frames, each blurred by the other's box, "
        f"agree best, within +-{DIRECTION_SPAN_DEG:g} deg of the joint residual's",
    }


def _motion_border(reach: float, direction: float, shape, pad: int) -> tuple[int, int]:
    """The border (across rows, across columns) of the padded frames inside which no box of
    `reach` px along the motion touches the padding: the same pixels for every candidate
    (scored on each one's own, a shapes scene's long boxes left a flat middle to be scored
    and read a 5 px box as 14), keeping multi_exposure_folds.MIN_SCORED_PX."""
    theta = np.deg2rad(direction)
    along_y, along_x = abs(np.sin(theta)) * reach + 1, abs(np.cos(theta)) * reach + 1
    by = scored_margin(int(np.ceil(along_y)), shape[0])
    bx = scored_margin(int(np.ceil(along_x)), shape[1])
    return pad + by, pad + bx


def _refined(curve: dict[float, float], score, step: float) -> float:
    """SPEED_PASSES passes of 5 speeds around the best in `curve` (filled in), the step halved
    each pass; the best speed."""
    speed = min(curve, key=curve.get)
    for _ in range(SPEED_PASSES):
        for v in np.clip(speed + np.linspace(-step, step, 5), 0, None):
            if float(v) not in curve:
                curve[float(v)] = score(float(v))
        speed = min(curve, key=curve.get)
        step /= 2
    return speed


def _tikhonov(data, transfer, weight):
    return deblur.tikhonov(data, transfer, jnp.asarray(weight, data.dtype))


def left_out_speed(
    frames,
    exposures,
    direction: float,
    offsets,
    max_blur_px: float,
    dtype,
    root_weights,
    best_left_out,
) -> tuple[list[float], dict]:
    """The speed (lengths = speed x exposures, the boxes centred at `offsets`) whose l2 fit,
    at its own best weight, best predicts each frame left out: best_left_out(frames, otf,
    border) -> that left-out score, over the pixels that the longest box searched does not
    reach the padding from (_motion_border). `root_weights`: the square roots of the frames'
    data weights."""
    exposures = np.asarray(exposures, float)
    offsets = np.asarray(offsets, float)
    top = max_blur_px / exposures.max()
    pad = int(np.ceil(max_blur_px / 2 + np.max(np.abs(offsets)))) + PAD_SLACK_PX
    root = jnp.asarray(root_weights, dtype)[:, None, None]
    padded = deblur.pad_frames(frames, pad) * root
    border = _motion_border(
        max_blur_px / 2 + float(np.max(np.abs(offsets))), direction, frames.shape[1:], pad
    )

    def score(speed: float) -> float:
        lengths = speed * exposures
        otf = box_otf(padded.shape[1:], jnp.asarray(lengths, dtype), direction, dtype, offsets)
        value = best_left_out(padded, otf * root, border)
        return float(value) if np.isfinite(value) else np.inf

    speeds = np.linspace(0.0, top, LEFT_OUT_STEPS)
    curve = {float(v): score(v) for v in speeds}
    speed = _refined(curve, score, speeds[1] - speeds[0])
    lengths = [float(v) for v in speed * exposures]
    return lengths, {
        "blur_lengths_px": lengths,
        "left_out_by_speed": [[round(k, 4), v] for k, v in sorted(curve.items())],
        "reason": "the speed whose l2 fit to the other frames, at its own best weight, best "
        "predicts each frame left out (mean squared miss per scored pixel)",
    }
