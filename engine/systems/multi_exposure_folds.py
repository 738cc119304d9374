"""multi_exposure's folds: each frame left out in turn, and how well a fit to the others
predicts it (the weight search of engine.systems.multi_exposure and the refinement test of
engine.systems.multi_exposure_refine score the same folds)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from engine.operators.multi_exposure import blur

# the scene goes on past the border: frames are padded (reflected) by a box's reach plus this
# before a Fourier-exact solve, which then never wraps one border onto the other
PAD_SLACK_PX = 8
MIN_SCORED_PX = 16  # misses are scored over at least this much of each frame


def scored_margin(reach: int, size: int) -> int:
    """How far inside a frame of `size` px misses are scored: a box's `reach`, shrunk so that
    MIN_SCORED_PX stay scored."""
    return min(reach, max((size - MIN_SCORED_PX) // 2, 0))


def left_out_fits(frames, otf, fit, weight: float):
    """Each frame left out in turn: (j, the frames and transfer functions with frame j at zero
    weight, the fit to them). A left-out frame keeps its place, so every fit has one shape."""
    for j in range(frames.shape[0]):
        keep = jnp.asarray(np.arange(frames.shape[0]) != j, frames.dtype)[:, None, None]
        data, transfer = frames * keep, otf * keep
        yield j, data, transfer, fit(data, transfer, weight)


def left_out_misses(x, frames, otf, j: int, border: int | tuple[int, int]) -> np.ndarray:
    """The squared miss of x blurred by frame j's box against frame j, `border` px inside the
    padded frames' edge (where the reflected padding is the blur of no scene); a pair is the
    border across the rows and across the columns."""
    by, bx = (border, border) if isinstance(border, int) else border
    miss = blur(x, otf[j : j + 1]) - frames[j : j + 1]
    return np.asarray(miss[:, by : miss.shape[1] - by, bx : miss.shape[2] - bx], np.float64) ** 2
