"""multi_exposure with blur_lengths_px "estimate": the speed the joint residual found, refined
by leaving each frame out.

The joint Tikhonov residual (multi_exposure._estimate) reads the speed a few % off on most zoo
members (4.82 for 5 px on still photographs and shapes), which costs 0.2-2 dB at the PSNRs
those members reach. With the boxes where they were found (offsets estimated or given), every
length is scaled by a common factor on a 1 % grid of +-15 % (up to ROUNDS times where the best
lies at the grid's edge), and the factor kept is the one whose Tikhonov fit to the other frames
best predicts each frame left out, as the weight search scores them. The grid and the rounds
were set before any run and not tuned. With the alignments of _estimate, on zoo seeds 100 and
11 (36 members, direction given): median gain over the best single frame +1.66 -> +3.40 dB;
seed 41's first nine (not looked at while choosing): every moving member but one smooth field
within 0.2 dB of the gain with the true lengths (it was 2.6 and 6.6 dB short on two). Smooth
fields still fail: a registered smooth field reads 1-2 px boxes for 5 and loses 2-9 dB. Run
only with three frames or more (multi_exposure.MIN_FRAMES_TO_REFINE_SPEED).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from engine import deblur
from engine.operators.multi_exposure import box_otf
from engine.systems.multi_exposure_folds import (
    PAD_SLACK_PX,
    left_out_fits,
    left_out_misses,
    scored_margin,
)

SCALES = 1.0 + np.linspace(-0.15, 0.15, 31)
ROUNDS = 3


def _tikhonov(data, transfer, weight):
    return deblur.tikhonov(data, transfer, jnp.asarray(weight, data.dtype))


def refine_speed(
    frames, lengths, direction: float, offsets, dtype, weight: float
) -> tuple[list[float], dict]:
    """The lengths scaled by the factor that predicts the left-out frames best; the report."""
    lengths = np.asarray(lengths, float)
    offsets = np.asarray(offsets, float)
    largest = float(np.max(lengths)) * float(SCALES[-1]) ** ROUNDS
    reach = int(np.ceil(largest / 2 + np.max(np.abs(offsets))))
    pad = reach + PAD_SLACK_PX
    padded = deblur.pad_frames(frames, pad)
    border = pad + scored_margin(reach, min(frames.shape[1:]))

    def score(factor: float) -> float:
        otf = box_otf(
            padded.shape[1:], jnp.asarray(lengths * factor, dtype), direction, dtype, offsets
        )
        total = sum(
            float(left_out_misses(x, padded, otf, j, border).sum())
            for j, _, _, x in left_out_fits(padded, otf, _tikhonov, weight)
        )
        return total if np.isfinite(total) else np.inf

    factor, curve = 1.0, []
    for _ in range(ROUNDS):
        trials = [(score(factor * s), factor * s) for s in SCALES]
        curve += [[round(f, 4), v] for v, f in trials]
        _, best = min(trials)
        interior = SCALES[0] * factor < best < SCALES[-1] * factor
        factor = best
        if interior:
            break
    refined = [float(v) for v in lengths * factor]
    return refined, {
        "factor": float(factor),
        "from_px": [float(v) for v in lengths],
        "left_out_by_factor": curve,
        "reason": (
            f"every length x {factor:.2f}: the factor whose Tikhonov fit to the other frames "
            "best predicts each frame left out"
        ),
    }
