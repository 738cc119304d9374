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
from engine.systems.multi_exposure_folds import MIN_SCORED_PX, PAD_SLACK_PX, scored_margin

OFFSET_SLACK_PX = 4.0  # offsets searched over +-(L_max / 2 + slack)
OFFSET_PASSES = 3
COARSE_STEP_PX, FINE_STEP_PX = 0.5, 0.1
# Found again once the lengths have been read (the centres barely move with the lengths: each
# frame's box centre is where its blur's mass sits), within this of where they were found; set
# once, not tuned
AGAIN_SPAN_PX = 1.5


def _scored(shape: tuple[int, int], pad: int, reach: int) -> tuple[slice, slice]:
    """Of a frame of `shape` padded by `pad`, the frame less a box's reach from its border
    (keeping at least multi_exposure_folds.MIN_SCORED_PX), as slices of the padded frame."""
    cut = []
    for n in shape:
        margin = scored_margin(reach, n)
        cut.append(slice(pad + margin, pad + n - margin))
    return cut[0], cut[1]


def cross_blur_disagreement(frames, pad: int, dtype, margin_px: int | None = None, noise=None):
    """A jitted (lengths, offsets, direction) -> the sum over pairs of frames of
    ||h_j * y_k - h_k * y_j||^2 inside the frames (padded by `pad`, reflected, which is not
    data): `margin_px` from their border, or (None) each candidate's own reach along the
    motion from it, as a mean per pixel, so that candidates are scored on what each can see.
    With `noise` (each frame's sigma), each pair's is divided by its noise's expectation,
    sigma_k^2 ||h_j||^2 + sigma_j^2 ||h_k||^2: the noise then adds the same whatever the
    boxes, where unnormalised it favours long boxes (they smooth the noise away)."""
    padded = deblur.pad_frames(jnp.asarray(frames, dtype), pad)
    shape = padded.shape[1:]
    height, width = frames.shape[1:]
    spectra = jnp.fft.fft2(padded)
    count = len(frames)
    pairs = [(j, k) for j in range(count) for k in range(j + 1, count)]
    variance = None if noise is None else jnp.asarray(np.asarray(noise) ** 2, dtype)
    if margin_px is not None:
        rows, cols = _scored((height, width), pad, margin_px)
    ys = jnp.arange(shape[0], dtype=dtype)[:, None]
    xs = jnp.arange(shape[1], dtype=dtype)[None, :]

    def inside(lengths, offsets, direction) -> jax.Array:
        reach = jnp.max(lengths) / 2 + jnp.max(jnp.abs(offsets)) + 1.0  # +1: the box's edge
        theta = jnp.deg2rad(direction)
        keep_y = jnp.maximum(height - MIN_SCORED_PX, 0) // 2
        keep_x = jnp.maximum(width - MIN_SCORED_PX, 0) // 2
        my = jnp.minimum(jnp.ceil(reach * jnp.abs(jnp.sin(theta))), keep_y)
        mx = jnp.minimum(jnp.ceil(reach * jnp.abs(jnp.cos(theta))), keep_x)
        rows_in = (ys >= pad + my) & (ys < pad + height - my)
        cols_in = (xs >= pad + mx) & (xs < pad + width - mx)
        return (rows_in & cols_in).astype(dtype)

    @jax.jit
    def disagreement(lengths, offsets, direction) -> jax.Array:
        otf = box_otf(shape, lengths, direction, dtype, offsets=offsets)
        energy = jnp.mean(jnp.abs(otf) ** 2, axis=(1, 2))  # ||h_k||^2, by Parseval
        window = None if margin_px is not None else inside(lengths, offsets, direction)
        total = jnp.zeros((), dtype)
        for j, k in pairs:
            miss = jnp.real(jnp.fft.ifft2(otf[j] * spectra[k] - otf[k] * spectra[j]))
            if window is None:
                pair = jnp.sum(miss[rows, cols] ** 2)
            else:
                pair = jnp.sum(window * miss**2) / jnp.sum(window)
            if variance is not None:
                pair = pair / (variance[k] * energy[j] + variance[j] * energy[k])
            total = total + pair
        return total

    return disagreement


def estimate_offsets(
    frames, lengths, direction: float, dtype, around=None
) -> tuple[np.ndarray, float]:
    """Each frame's box centre along the motion (px, mean zero), by coordinate search on the
    pairs' cross-blur disagreement: a COARSE_STEP_PX grid over +-(L_max / 2 +
    OFFSET_SLACK_PX) (or, from offsets found before, `around`, over +-AGAIN_SPAN_PX of each),
    then FINE_STEP_PX around the best, frame by frame, OFFSET_PASSES times (frame 0
    anchors). Returns the offsets and the disagreement at them."""
    longest = float(np.max(np.asarray(lengths)))
    span = longest / 2 + OFFSET_SLACK_PX
    start = np.zeros(len(lengths)) if around is None else np.asarray(around, float)
    reach = max(span, float(np.max(np.abs(start))) + AGAIN_SPAN_PX)
    pad = int(np.ceil(longest / 2 + reach)) + PAD_SLACK_PX
    disagreement = cross_blur_disagreement(frames, pad, dtype, margin_px=int(np.ceil(longest)))
    boxes = jnp.asarray(lengths, dtype)
    angle = jnp.asarray(direction, dtype)

    def score(offsets: np.ndarray) -> float:
        return float(disagreement(boxes, jnp.asarray(offsets, dtype), angle))

    def coarse(centre: float) -> np.ndarray:
        if around is None:
            return np.arange(-span, span + 1e-9, COARSE_STEP_PX)
        return centre + np.arange(-AGAIN_SPAN_PX, AGAIN_SPAN_PX + 1e-9, COARSE_STEP_PX)

    offsets = start.copy()
    fine = np.arange(-COARSE_STEP_PX, COARSE_STEP_PX + 1e-9, FINE_STEP_PX)
    best = score(offsets)
    for _ in range(OFFSET_PASSES):
        for k in range(len(offsets)):
            for grid in (coarse(offsets[k]), offsets[k] + fine):
                for value in grid:
                    trial = offsets.copy()
                    trial[k] = value
                    if (value_score := score(trial)) < best:
                        best, offsets = value_score, trial
    return offsets - offsets.mean(), best
