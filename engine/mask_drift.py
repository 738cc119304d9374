"""Mask drift: the coded-exposure mask moves by a pixel or two between calibration and
capture, and one pixel off costs most of the reconstruction. `model.mask_offset` shifts the
given mask (like numpy.roll, sub-pixel by bilinear interpolation) or estimates the shift.

The estimate scores each candidate offset by a short GAP-TV on a central crop: how well it
predicts held-out measurements from the others (p2c2: its data residual). With the right mask
the TV-smooth estimate explains the measurements; with a shifted one the code no longer lines
up with the scene. A +-SEARCH_PX whole-pixel grid, the vertex of the V through its best point
and neighbours, then a golden-section search on each axis to 0.01 px; a whole-pixel offset is
kept unless the fraction scores clearly better.
"""

from __future__ import annotations

from collections.abc import Callable

import jax.numpy as jnp
import numpy as np

from engine.operators.base import LinearOperator
from engine.solvers.common import relative_misfit
from engine.solvers.gap import gap_denoise

# The system's operator for a mask (T, H, W) and a number of snapshots: CodedExposure, or P2C2
# with its binning factor; the binning is read from the mask's and the measurements' widths.
OperatorFor = Callable[[jnp.ndarray, int], LinearOperator]

SEARCH_PX = 3  # the drift range: a pixel or two, with a margin
# A fractional misalignment of a random code costs as much as it looks: the residual's minimum
# is a narrow V (0.017 at the true offset against 0.025 at 0.1 px off on a smooth zoo scene), so
# the search refines to a hundredth of a pixel, first within +-0.5 px, then within +-0.1 px.
REFINE_HALF_WIDTHS = (0.5, 0.1)
REFINE_TOLERANCE_PX = 0.01
# from {5, 8, 12, 20, 40} on zoo seed 41 (6 members) and Drop: with fewer the TV estimate has
# not settled; checked on zoo seed 43, the second public mask and p2c2
SCORE_ITERATIONS = 20
SCORE_TV_WEIGHT = 0.3  # the published GAP-TV weight on the [0, 1] scale
SCORE_CROP_PX = 128  # the central crop scored (the cost does not grow with the frame)
SCORE_SNAPSHOTS = 2
# Each candidate is scored by how well GAP-TV on the other measurements predicts the held-out
# ones (a plain residual favours blended masks: they are easier to fit whatever the truth):
# 10 % of them, more on a small sensor so that at least MIN_HELD_OUT are scored, at most 25 %.
# Not for p2c2: a binned pixel held out hides s x s pixels of code, and predicting it says
# little of the mask there; its residual was measured to find whole-pixel drifts exactly.
HOLD_OUT_FRACTION = (0.1, 0.25)
MIN_HELD_OUT = 400
INTEGER_MARGIN = 0.02  # relative score; see estimate_mask_offset


def shifted_mask(mask: np.ndarray, dy: float, dx: float) -> np.ndarray:
    """The mask moved by (dy, dx) pixels along its last two axes: numpy.roll for integers,
    bilinear between the four neighbouring integer rolls otherwise."""
    iy, ix = int(np.floor(dy)), int(np.floor(dx))
    fy, fx = dy - iy, dx - ix
    base = np.roll(mask, (iy, ix), axis=(-2, -1))
    if fy == 0 and fx == 0:
        return base
    down = np.roll(base, 1, axis=-2)
    return (
        (1 - fy) * (1 - fx) * base
        + fy * (1 - fx) * down
        + (1 - fy) * fx * np.roll(base, 1, axis=-1)
        + fy * fx * np.roll(down, 1, axis=-1)
    ).astype(mask.dtype)


def _crop(h: int, w: int, factor: int) -> tuple[slice, slice]:
    """The central window scored, a multiple of the sensor's binning factor."""

    def side(n: int) -> slice:
        size = min(n, SCORE_CROP_PX) // factor * factor
        start = (n - size) // 2 // factor * factor
        return slice(start, start + size)

    return side(h), side(w)


def estimate_mask_offset(
    mask: np.ndarray, y: np.ndarray, operator_for: OperatorFor, terms: np.ndarray | None
) -> tuple[tuple[float, float], dict]:
    """The (dy, dx) whose shifted mask best explains y (internal scale), and the report."""
    factor = mask.shape[-1] // y.shape[-1]  # the sensor's binning (P2C2), 1 for coded exposure
    rows, cols = _crop(*mask.shape[-2:], factor)
    sensor_rows = slice(rows.start // factor, rows.stop // factor)
    sensor_cols = slice(cols.start // factor, cols.stop // factor)
    k = min(SCORE_SNAPSHOTS, y.shape[0])
    y_crop = jnp.asarray(y[:k, sensor_rows, sensor_cols])
    given = np.ones(y_crop.shape, np.int8) if terms is None else terms[:k, sensor_rows, sensor_cols]
    fraction = float(np.clip(MIN_HELD_OUT / y_crop.size, *HOLD_OUT_FRACTION))
    held = (np.random.default_rng(0).random(y_crop.shape) < fraction) & (given == 1)
    if factor == 1:
        terms_crop = jnp.asarray(np.where(held, 0, given))
        scored = jnp.asarray(held, y_crop.dtype)
    else:  # a held-out binned pixel hides s*s pixels of code: scored by the residual instead
        held = given == 1
        terms_crop = jnp.asarray(given)
        scored = jnp.asarray(held, y_crop.dtype)

    def score(dy: float, dx: float) -> float:
        used = jnp.asarray(shifted_mask(mask, dy, dx)[:, rows, cols])
        op = operator_for(used, k)
        x, _ = gap_denoise(
            op,
            y_crop,
            "tv_per_frame",
            SCORE_TV_WEIGHT,
            5,
            max_iter=SCORE_ITERATIONS,
            terms=terms_crop,
        )
        return float(relative_misfit(op.forward(x), y_crop, scored))

    offsets = range(-SEARCH_PX, SEARCH_PX + 1)
    grid = np.array([[score(float(dy), float(dx)) for dx in offsets] for dy in offsets])
    iy, ix = np.unravel_index(int(np.argmin(grid)), grid.shape)
    best = [
        offsets[iy] + _v_vertex(grid[:, ix], iy),
        offsets[ix] + _v_vertex(grid[iy, :], ix),
    ]
    trail = []
    for half_width in REFINE_HALF_WIDTHS:  # the minimum is sharp: refine each axis in turn
        for axis in (0, 1):

            def along(v: float, axis: int = axis) -> float:
                point = list(best)
                point[axis] = v
                s = score(*point)
                trail.append([*point, s])
                return s

            best[axis] = _golden_minimum(along, best[axis] - half_width, best[axis] + half_width)
    best = [round(v / REFINE_TOLERANCE_PX) * REFINE_TOLERANCE_PX for v in best]
    best_score = score(*best)
    # Any squared-error score favours a slightly blended mask (its predictions are shrunk), so
    # a whole-pixel drift, the common case, would come back a few hundredths off, which costs
    # half a dB: the nearest integer offset is kept unless the fraction scores clearly better.
    nearest = [float(round(v)) for v in best]
    if nearest != best and (near_score := score(*nearest)) <= best_score * (1 + INTEGER_MARGIN):
        best, best_score = nearest, near_score
    report = {
        "mask_offset": [round(best[0], 4), round(best[1], 4)],
        "mask_offset_reason": (
            "estimate: the offset whose shifted mask gives the smallest "
            + (
                f"error predicting {int(held.sum())} held-out measurements"
                if factor == 1
                else "data residual"
            )
            + f" ({best_score:.4g} relative) after "
            f"{SCORE_ITERATIONS} GAP-TV iterations on the "
            f"central {rows.stop - rows.start}x{cols.stop - cols.start} px: an integer grid "
            f"within +-{SEARCH_PX} px, the vertex of the V through its best point, then each "
            f"axis by golden-section search to {REFINE_TOLERANCE_PX} px"
        ),
        "mask_offset_scores": {
            "offsets_px": list(offsets),
            "grid": [[round(float(v), 6) for v in row] for row in grid],
            "refinement": [[round(a, 4), round(b, 4), round(c, 6)] for a, b, c in trail],
        },
    }
    return (best[0], best[1]), report


def _golden_minimum(f, lo: float, hi: float) -> float:
    """The minimiser of a unimodal f on [lo, hi], to REFINE_TOLERANCE_PX."""
    ratio = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = f(c), f(d)
    while b - a > REFINE_TOLERANCE_PX:
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - ratio * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + ratio * (b - a)
            fd = f(d)
    return float((a + b) / 2)


def _v_vertex(scores: np.ndarray, i: int) -> float:
    """Sub-pixel position of a minimum at index i: the vertex of the symmetric V through the
    scores at i-1, i, i+1 (0 at the grid's edge). Scoring blended (fractional) masks directly
    would favour them: a blurred code is easier to fit, whatever the true offset."""
    if i == 0 or i == len(scores) - 1:
        return 0.0
    left, mid, right = scores[i - 1], scores[i], scores[i + 1]
    rise = max(left, right) - mid
    if rise <= 0:
        return 0.0
    return float(np.clip((left - right) / (2 * rise), -0.5, 0.5))


def resolve_mask_offset(
    option, mask: np.ndarray, y: np.ndarray, operator_for: OperatorFor, terms: np.ndarray | None
) -> tuple[np.ndarray, dict]:
    """The mask to use under `model.mask_offset`, and what the report says of it."""
    if option is None:
        return mask, {"mask_offset": None, "mask_offset_reason": "null: the mask as given"}
    if option == "estimate":
        (dy, dx), report = estimate_mask_offset(mask, y, operator_for, terms)
    else:
        dy, dx = float(option[0]), float(option[1])
        report = {"mask_offset": [dy, dx], "mask_offset_reason": "given by model.mask_offset"}
    return shifted_mask(mask, dy, dx), report
