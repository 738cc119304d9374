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

They stand only where the frames can place them (estimate_offsets): the search on half the
bands along the motion must beat registered on the other half by SIGNIFICANCE_SE (2, the
hold-out's, not tuned). Zoo seeds 100, 11, 41 and 200 (36 moving members): 34 stand at z -3.1
to -47; the two that do not are seed 200's shapes crossing object (edges only at the border,
found 7 px off before: -5.25 -> +4.97 dB) and seed 11's slow noisy photograph (+1.18 ->
+1.38, its true offsets +1.40). Stripes along the motion (no box changes them), 36 captures:
z -2.3 to +2.6, four of them past -2 (-2.06 to -2.21).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from engine import deblur
from engine.auto.holdout import SIGNIFICANCE_SE, paired_z
from engine.operators.multi_exposure import box_otf, box_parts, shifted_box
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


# The scores below are jitted once at module level, the frames' spectra an argument: built per
# call as closures over the spectra they were compiled again for every capture, the spectra
# baked in as constants (0.9 s of a 3.8 s multi_exposure reconstruction with its offsets
# searched, and no persistent-cache hit across captures)


def _spectra(frames, pad: int, dtype) -> jax.Array:
    """The frames padded by `pad` (reflected, which is not data), Fourier transformed."""
    return jnp.fft.fft2(deblur.pad_frames(jnp.asarray(frames, dtype), pad))


def _pair_misses(spectra, otf) -> list[tuple[int, int, jax.Array]]:
    """Each pair's h_j * y_k - h_k * y_j over the padded frames."""
    count = spectra.shape[0]
    return [
        (j, k, jnp.real(jnp.fft.ifft2(otf[j] * spectra[k] - otf[k] * spectra[j])))
        for j in range(count)
        for k in range(j + 1, count)
    ]


@functools.partial(jax.jit, static_argnames=("rows", "cols", "dtype"))
def _squared_misses(spectra, lengths, offsets, direction, rows, cols, dtype) -> jax.Array:
    otf = box_otf(spectra.shape[1:], lengths, direction, dtype, offsets=offsets)
    window = (slice(*rows), slice(*cols))
    return jnp.stack([miss[window] ** 2 for _, _, miss in _pair_misses(spectra, otf)])


@functools.partial(jax.jit, static_argnames=("rows", "cols"))
def _moved_score(spectra, centred, along, otf, moving, value, where, rows, cols):
    """The squared misses of every pair summed where `where` is 1, frame `moving`'s box at
    `value` and every other frame's transfer function as in `otf` (shifted_box at the offsets
    held): a coordinate search's trial computes one frame's phase, not every frame's sinc and
    phase (which were two thirds of a trial's time)."""
    otf = otf.at[moving].set(shifted_box(centred[moving], along, value))
    window = (slice(*rows), slice(*cols))
    return sum(jnp.sum(miss[window] ** 2 * where) for _, _, miss in _pair_misses(spectra, otf))


_held_otf = jax.jit(shifted_box)  # the frames' transfer functions at the offsets held


def _window(shape, pad: int, margin_px: int, dtype) -> dict:
    """_squared_misses' static arguments: the rows and columns it scores, at `margin_px` or
    more from the border of frames of `shape` padded by `pad` (_scored), and the dtype."""
    rows, cols = _scored(shape, pad, margin_px)
    return {"rows": (rows.start, rows.stop), "cols": (cols.start, cols.stop), "dtype": dtype}


@functools.partial(jax.jit, static_argnames=("frame_shape", "pad", "dtype"))
def _disagreement(spectra, variance, lengths, offsets, direction, frame_shape, pad, dtype):
    height, width = frame_shape
    ys = jnp.arange(spectra.shape[1], dtype=dtype)[:, None]
    xs = jnp.arange(spectra.shape[2], dtype=dtype)[None, :]
    # each candidate's own reach along the motion from the border: +1 for the box's edge
    reach = jnp.max(lengths) / 2 + jnp.max(jnp.abs(offsets)) + 1.0
    theta = jnp.deg2rad(direction)
    keep_y = max(height - MIN_SCORED_PX, 0) // 2
    keep_x = max(width - MIN_SCORED_PX, 0) // 2
    my = jnp.minimum(jnp.ceil(reach * jnp.abs(jnp.sin(theta))), keep_y)
    mx = jnp.minimum(jnp.ceil(reach * jnp.abs(jnp.cos(theta))), keep_x)
    rows_in = (ys >= pad + my) & (ys < pad + height - my)
    cols_in = (xs >= pad + mx) & (xs < pad + width - mx)
    window = (rows_in & cols_in).astype(dtype)
    otf = box_otf(spectra.shape[1:], lengths, direction, dtype, offsets=offsets)
    energy = jnp.mean(jnp.abs(otf) ** 2, axis=(1, 2))  # ||h_k||^2, by Parseval
    total = jnp.zeros((), dtype)
    for j, k, miss in _pair_misses(spectra, otf):
        pair = jnp.sum(window * miss**2) / jnp.sum(window)
        total = total + pair / (variance[k] * energy[j] + variance[j] * energy[k])
    return total


def cross_blur_disagreement(frames, pad: int, dtype, noise):
    """A jitted (lengths, offsets, direction) -> the sum over pairs of frames of
    ||h_j * y_k - h_k * y_j||^2 inside the frames (padded by `pad`, reflected, which is not
    data), each candidate's own reach along the motion from their border, as a mean per
    pixel, so that candidates are scored on what each can see; each pair's divided by its
    noise's expectation, sigma_k^2 ||h_j||^2 + sigma_j^2 ||h_k||^2 (`noise`: each frame's
    sigma): the noise then adds the same whatever the boxes, where unnormalised it favours
    long boxes (they smooth the noise away)."""
    variance = jnp.asarray(np.asarray(noise) ** 2, dtype)
    return functools.partial(
        _disagreement,
        _spectra(frames, pad, dtype),
        variance,
        frame_shape=tuple(int(n) for n in frames.shape[1:]),
        pad=int(pad),
        dtype=np.dtype(dtype),
    )


def across_bands(shape, pad: int, margin_px: int, direction: float) -> np.ndarray:
    """Of the window _squared_misses scores, each pixel's 1-px band
    parallel to the motion (an index; rounded position across the motion). The cross-blur
    filters along the motion only, so the noise of one band is (nearly) independent of the
    others': the even bands can place the offsets and the odd ones judge them, band by band
    (a band's pixels share the noise that the boxes blurred along it)."""
    rows, cols = _scored(shape, pad, margin_px)
    ys = np.arange(pad + shape[0] + pad)[rows][:, None]
    xs = np.arange(pad + shape[1] + pad)[cols][None, :]
    theta = np.deg2rad(direction)
    across = xs * np.sin(theta) + ys * np.cos(theta)  # constant along the motion (box_otf's)
    band = np.floor(across + 0.5).astype(int)
    return band - band.min()


def estimate_offsets(
    frames, lengths, direction: float, dtype, around=None
) -> tuple[np.ndarray, dict]:
    """Each frame's box centre along the motion (px, mean zero), by coordinate search on the
    pairs' cross-blur disagreement: a COARSE_STEP_PX grid over +-(L_max / 2 +
    OFFSET_SLACK_PX) (or, from offsets found before, `around`, over +-AGAIN_SPAN_PX of each),
    then FINE_STEP_PX around the best, frame by frame, OFFSET_PASSES times (frame 0 anchors).

    They stand only where the frames can place them: the same search on the even bands
    parallel to the motion (across_bands) must make the frames agree better on the odd ones
    than where the search started (registered, or `around`), by the paired z of their squared
    misses below -SIGNIFICANCE_SE; else the start stands. Judged on the pixels it searched,
    the least of hundreds of trials is below the start's by the noise alone (stripes along
    the motion, which no box changes: z down to -3.7); and where the frames show nothing
    along the motion inside the scored window it lies anywhere (an unseen zoo member whose
    only edges touch the border: 7 px off, -5.25 dB). Returns the offsets (the search on
    every pixel) and a report (z, whether they stand, why)."""
    start = np.zeros(len(lengths)) if around is None else np.asarray(around, float)
    if len(lengths) < 2:
        reason = "one frame: no other to place its box against, centred"
        return np.zeros(len(lengths)), {"z": 0.0, "estimated": False, "reason": reason}
    longest = float(np.max(np.asarray(lengths)))
    span = longest / 2 + OFFSET_SLACK_PX
    reach = max(span, float(np.max(np.abs(start))) + AGAIN_SPAN_PX)
    pad = int(np.ceil(longest / 2 + reach)) + PAD_SLACK_PX
    margin = int(np.ceil(longest))
    band = across_bands(frames.shape[1:], pad, margin, direction)
    even, odd = band % 2 == 0, band % 2 == 1
    boxes = jnp.asarray(lengths, dtype)
    angle = jnp.asarray(direction, dtype)
    spectra = _spectra(frames, pad, dtype)
    window = _window(frames.shape[1:], pad, margin, np.dtype(dtype))

    def squares(lengths, offsets, direction):
        return _squared_misses(spectra, lengths, offsets, direction, **window)

    centred, along = box_parts(spectra.shape[1:], boxes, angle, dtype)
    scored = {"rows": window["rows"], "cols": window["cols"]}

    def search(where: np.ndarray) -> np.ndarray:
        where = jnp.asarray(where, dtype)

        def moved(otf, k: int, value: float) -> float:
            k, value = jnp.asarray(k, jnp.int32), jnp.asarray(value, dtype)
            return float(_moved_score(spectra, centred, along, otf, k, value, where, **scored))

        def coarse(centre: float) -> np.ndarray:
            if around is None:
                return np.arange(-span, span + 1e-9, COARSE_STEP_PX)
            return centre + np.arange(-AGAIN_SPAN_PX, AGAIN_SPAN_PX + 1e-9, COARSE_STEP_PX)

        offsets = start.copy()
        fine = np.arange(-COARSE_STEP_PX, COARSE_STEP_PX + 1e-9, FINE_STEP_PX)
        otf = _held_otf(centred, along, jnp.asarray(offsets, dtype))
        best = moved(otf, 0, offsets[0])
        for _ in range(OFFSET_PASSES):
            for k in range(len(offsets)):
                for grid in (coarse(offsets[k]), offsets[k] + fine):
                    for value in grid:
                        if (value_score := moved(otf, k, value)) < best:
                            best, offsets = value_score, offsets.copy()
                            offsets[k] = value
                    otf = _held_otf(centred, along, jnp.asarray(offsets, dtype))
        return offsets

    def misses(at: np.ndarray) -> np.ndarray:
        """The squared misses summed over each odd band (every pair: they share frames, so
        their noises are not independent of each other): one independent sample a band."""
        pixels = np.asarray(squares(boxes, jnp.asarray(at, dtype), angle), np.float64)
        sums = np.bincount(band[odd], pixels.sum(axis=0)[odd], minlength=band.max() + 1)
        return sums[1::2]

    placed = search(even)
    z = paired_z(misses(placed), misses(start)) if not np.array_equal(placed, start) else 0.0
    stands = bool(z < -SIGNIFICANCE_SE)
    judged = (
        f"placed on half the bands along the motion, {z:+.2f} standard errors on the others "
        f"(-{SIGNIFICANCE_SE:g} asked)"
    )
    if around is None and stands:
        reason = (
            "estimated where each pair of frames, each blurred by the other's box, agree best "
            f"(coordinate search, {FINE_STEP_PX:g} px); better than registered: {judged}"
        )
    elif around is None:
        reason = (
            "registered (all boxes centred): the frames show too little along the motion to "
            f"place their boxes, the search's best no better than registered beyond the noise: "
            f"{judged}"
        )
    elif stands:
        reason = f"found again at these lengths within {AGAIN_SPAN_PX:g} px ({judged})"
    else:
        reason = f"searched again at these lengths: no move beyond the noise ({judged})"
    offsets = search(np.ones_like(even)) if stands else start
    report = {"z": float(z), "estimated": stands, "reason": reason}
    return offsets - offsets.mean(), report
