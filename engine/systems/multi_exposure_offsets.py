"""Where each multi_exposure frame's blur box sits along the motion, from the frames alone.

Two frames of one scene agree once each is blurred by the other's box: h_j * y_k = h_k * y_j
without noise, whatever the scene, so the offsets are sought where the sum over pairs of
||h_j * y_k - h_k * y_j||^2 is least, inside the frames (the reflected padding is not data).
The noise adds a term that, in expectation, no offset changes: the minimum is not pulled
toward any offset.

It replaced the joint Tikhonov model's residual (weight 1e-3, frame 0 held), which shrank
the offsets toward registered on smooth scenes. Zoo seeds 100 and 11 (bench
multi_exposure_headroom): the eight smooth members whose frames are not registered gained
+0.95..+3.05 dB over the best single frame with the residual's offsets, +1.59..+4.22 with these,
each within 0.2 dB of the gain with the true offsets; every other member of the two seeds within
0.22 dB of its true offsets' gain or above it (seed 11's still shapes member, which the residual's
offsets had put 1.0 dB above its true offsets', is now at them). Every frame is searched, frame 0
too: held, it was left 0.7 px off on a natural pan (0.5 dB) while the other two agreed. Zoo seed
41 (not looked at while choosing): every moving member's offsets within 0.15 px (the residual's:
0.33). No weight and nothing fitted: the grid is the residual's, one pass more.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from engine import deblur
from engine.operators.multi_exposure import box_otf
from engine.systems.multi_exposure_folds import PAD_SLACK_PX, scored_margin

OFFSET_SLACK_PX = 4.0  # offsets searched over +-(L_max / 2 + slack)
OFFSET_PASSES = 3
COARSE_STEP_PX, FINE_STEP_PX = 0.5, 0.1


def _scored(shape: tuple[int, int], pad: int, reach: int) -> tuple[slice, slice]:
    """Of a frame of `shape` padded by `pad`, the frame less a box's reach from its border
    (keeping at least multi_exposure_folds.MIN_SCORED_PX), as slices of the padded frame."""
    cut = []
    for n in shape:
        margin = scored_margin(reach, n)
        cut.append(slice(pad + margin, pad + n - margin))
    return cut[0], cut[1]


def estimate_offsets(frames, lengths, direction: float, dtype) -> tuple[np.ndarray, float]:
    """Each frame's box centre along the motion (px, mean zero), by coordinate search on the
    pairs' cross-blur disagreement: a COARSE_STEP_PX grid over +-(L_max / 2 +
    OFFSET_SLACK_PX), then FINE_STEP_PX around the best, frame by frame, OFFSET_PASSES times
    (frame 0 anchors). Returns the offsets and the disagreement at them."""
    longest = float(np.max(np.asarray(lengths)))
    span = longest / 2 + OFFSET_SLACK_PX
    pad = int(np.ceil(longest / 2 + span)) + PAD_SLACK_PX
    padded = deblur.pad_frames(jnp.asarray(frames, dtype), pad)
    shape = padded.shape[1:]
    rows, cols = _scored(tuple(frames.shape[1:]), pad, int(np.ceil(longest)))
    spectra = jnp.fft.fft2(padded)
    boxes = jnp.asarray(lengths, dtype)
    pairs = [(j, k) for j in range(len(lengths)) for k in range(j + 1, len(lengths))]

    @jax.jit
    def disagreement(offsets: jax.Array) -> jax.Array:
        otf = box_otf(shape, boxes, direction, dtype, offsets=offsets)
        total = jnp.zeros((), dtype)
        for j, k in pairs:
            miss = jnp.real(jnp.fft.ifft2(otf[j] * spectra[k] - otf[k] * spectra[j]))
            total = total + jnp.sum(miss[rows, cols] ** 2)
        return total

    def score(offsets: np.ndarray) -> float:
        return float(disagreement(jnp.asarray(offsets, dtype)))

    offsets = np.zeros(len(lengths))
    coarse = np.arange(-span, span + 1e-9, COARSE_STEP_PX)
    fine = np.arange(-COARSE_STEP_PX, COARSE_STEP_PX + 1e-9, FINE_STEP_PX)
    best = score(offsets)
    for _ in range(OFFSET_PASSES):
        for k in range(len(offsets)):
            for grid in (coarse, offsets[k] + fine):
                for value in grid:
                    trial = offsets.copy()
                    trial[k] = value
                    if (value_score := score(trial)) < best:
                        best, offsets = value_score, trial
    return offsets - offsets.mean(), best
