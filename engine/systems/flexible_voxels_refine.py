"""flexible_voxels' refinement of the motion-aware merge: accelerated GAP with DeSCI's non-local
low-rank prior, started from the merge.

Every pixel measures one sub-interval of its frame, so A A^T = I and GAP's projection is exact:
the refinement keeps every measurement and lets groups of similar patches, matched within and
across sub-frames, fill in what each sub-frame did not see. The merge picks one interpretation
per pixel and keeps its errors (spatial interpolation of a sparse bin, or the motion inside a
long one); the refinement replaces them by what the rest of the video says.

Pixels the merge read at full resolution (r = 1: static within every frame and, with several
frames, alike in all of them), a whole PIN_WINDOW x PIN_WINDOW neighbourhood included, are
pinned to that reading: the merge is exact there up to the noise, and the prior's early, high
noise levels would smooth a still texture that one sample per pixel per frame cannot restore
(unpinned, a still natural texture lost 15 dB).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from scipy.ndimage import binary_erosion

from engine.solvers.driver import ProgressCallback, Trace
from engine.solvers.gap_nonlocal import gap_nonlocal_lowrank
from engine.systems.coded_exposure_quality import BALANCED

# Fitted on the zoo sample of seed 100 at F = 1 (18 members: natural / shapes / smooth,
# panning, a crossing object, still; 0-2 % noise), the start level from {20, 40, 60}/255 and
# the pin window from {none, 3, 5, 9}; checked on the recorded SCI crops (9 members), on the
# zoo sample of seed 7 at F = 1 and F = 2 (with the prototype, which scaled by the zoo's peak
# of 255 instead of the capture's), and in tests/engine/test_zoo.py (seed 11). The
# rest is coded_exposure's balanced schedule (engine.systems.coded_exposure_quality).
SIGMA_START = 40 / 255  # of the capture's peak
SIGMA_END = BALANCED.sigma_end
ROUNDS, ITERATIONS_PER_ROUND, CONFIG = (
    BALANCED.rounds,
    BALANCED.iterations_per_round,
    BALANCED.config,
)
PIN_WINDOW = 5
SAME_ACROSS_FRAMES = 0.02  # of the capture's range: a full-resolution pixel alike in all frames


def pinned_pixels(choice: np.ndarray, merged: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(mask (H, W), value (H, W)): the pixels read at full resolution in every frame, with the
    same value in each (within SAME_ACROSS_FRAMES of the range), over a whole PIN_WINDOW
    neighbourhood; the value is the merge's (frame 0's)."""
    frames = choice.shape[0]
    level = merged.reshape(frames, k, *merged.shape[1:])[:, 0]  # r = 1: constant in a frame
    span = max(float(np.ptp(merged)), np.finfo(np.float32).tiny)
    alike = np.ptp(level, axis=0) <= SAME_ACROSS_FRAMES * span
    full = (choice == 1).all(axis=0) & alike
    window = np.ones((PIN_WINDOW, PIN_WINDOW), bool)
    return binary_erosion(full, window, border_value=1), level[0]


def merge_alone(reason: str) -> dict:
    """The report of a capture that the refinement does not touch, and why."""
    return {"refinement": None, "refinement_reason": reason}


def refine(
    op,
    meas: np.ndarray,
    merged: np.ndarray,
    choice: np.ndarray,
    progress: ProgressCallback | None,
    keep: np.ndarray | None = None,
) -> tuple[np.ndarray, Trace | None, dict]:
    """The refined video (F*K, H, W), its trace (None when it did not run) and its report;
    keep (F, H, W; None: all) marks the measurements it fits."""
    height, width = meas.shape[-2:]
    peak = float(np.max(np.abs(meas)))
    if min(height, width) < CONFIG.patch:
        return (
            merged,
            None,
            merge_alone(
                f"frames of {height}x{width} are smaller than the {CONFIG.patch}x{CONFIG.patch} "
                "patches of the non-local prior: the merge alone"
            ),
        )
    if peak == 0:
        return merged, None, merge_alone("an all-zero capture: the merge (zeros) is exact")
    mask, value = pinned_pixels(choice, merged, op.k)
    y = jnp.asarray(meas / peak, op.dtype)
    terms = jnp.ones_like(y) if keep is None else jnp.asarray(keep, y.dtype)
    x, trace = gap_nonlocal_lowrank(
        op,
        y,
        jnp.asarray(merged / peak, op.dtype),
        SIGMA_START,
        SIGMA_END,
        ROUNDS,
        ITERATIONS_PER_ROUND,
        CONFIG,
        progress=progress,
        static=(jnp.asarray(mask), jnp.asarray(value / peak, op.dtype)),
        terms=terms,
    )
    report = {
        "refinement": "gap_nonlocal_lowrank",
        "refinement_reason": "GAP (exact: every pixel measures one sub-interval) with DeSCI's "
        f"non-local low-rank prior from the merge, {ROUNDS} rounds of {ITERATIONS_PER_ROUND} "
        f"iterations, noise level {SIGMA_START * 255:g}/255 -> {SIGMA_END * 255:g}/255 of the "
        f"peak; pixels read at full resolution over a {PIN_WINDOW}x{PIN_WINDOW} neighbourhood "
        "kept at that reading",
        "refinement_pinned_fraction": float(np.mean(mask)),
    }
    # GAP's last step is the denoiser; a last projection (A A^T = I) puts every measurement
    # back exactly, as the merge keeps it (equal or up to 0.1 dB better on the zoo sample)
    x = x + op.adjoint(terms * (y - op.forward(x)))
    return np.asarray(x) * peak, trace, report
