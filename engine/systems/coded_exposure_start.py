"""Which GAP start coded_exposure's quality mode refines: per-frame TV, 3-D TV, or spatial TV
with sparse changes in time.

The non-local rounds keep much of what their start got wrong. Per-frame TV (the published
GAP-TV) leaves every sub-frame free, which fast motion needs (the SCI benchmark scenes: 1.4-1.6
dB better than a 3-D TV start at both levels); 3-D TV makes the sub-frames agree where the scene
does not move, which still backgrounds and crossing objects need (the zoo's still and object
members: up to 10 dB better). Isotropic 3-D TV still lets noise into the sub-frames of a still
scene (zoo seed 100: its two still members at 1 % noise ended 2.6-2.9 dB below the held
snapshot); spatial TV plus the L1 of the changes in time (engine.priors.TotalVariation's
time_ratio) keeps a still background still and lets a crossing object change where it passes.
No one start is right for every capture, so the capture decides: each
start runs GAP on all but a tenth of the linear measurements (chosen at random, the same for
all) and the one whose result predicts the left-out tenth best is kept. The hold-out fits
run on the capture's central window of at most 128 x 128 pixels (on every snapshot of the three
SCI scenes the choice was the same on windows of 96, 128 and 256 px, at a fifth of the time on
128), as many GAP iterations as the start itself (at 20 instead of 40, one zoo member of 27
flipped to the wrong start).
"""

from __future__ import annotations

import time
from typing import NamedTuple

import jax
import numpy as np

from engine.auto.holdout import HELD_OUT_FRACTION, HeldOut, held_out_split, paired_z
from engine.solvers.common import relative_misfit
from engine.solvers.gap import gap_denoise

WINDOW_PX = 128  # the hold-out fits' central window, per side


class Start(NamedTuple):
    denoiser: str  # a GAP denoiser (engine.solvers.gap.DENOISERS)
    weight: float
    inner: int


def _centred(n: int) -> slice:
    side = min(n, WINDOW_PX)
    return slice((n - side) // 2, (n - side) // 2 + side)


def central_window(shape: tuple[int, ...]) -> tuple[slice, slice]:
    """The central WINDOW_PX x WINDOW_PX (or smaller) window of frames of this (..., H, W)."""
    return _centred(shape[-2]), _centred(shape[-1])


def fit_start(op, y, start: Start, max_iter: int, terms=None, extra=(), **stops):
    """Accelerated GAP with the start's denoiser (stops: tol, time_budget_s): (x, trace)."""
    return gap_denoise(
        op,
        y,
        start.denoiser,
        start.weight,
        start.inner,
        max_iter=max_iter,
        accelerate=True,
        extra=extra,
        terms=terms,
        **stops,
    )


# A challenger start (right for fewer captures) replaces the best of the others only where it
# predicts the held-out measurements better by this many standard errors of the paired
# difference. Not the project's 2 (engine.auto.holdout.SIGNIFICANCE_SE): at 2 the sparse-changes
# start was kept from most still scenes where it gains (zoo seed 100: paired z -1.3 to -1.6 on
# two still members 10-13 dB better with it); at 0 (the plain minimum) it was chosen on four
# SCI snapshots where it loses (z -0.11 to -0.94; Traffic under the second mask -1.2 dB over its
# six). Fitted on zoo seed 100 and the SCI scenes under both masks; checked on seeds 11 and 23.
CHALLENGER_SE = 1.0


class StartChoice(NamedTuple):
    chosen: str
    report: dict  # scores, how
    seconds: float  # the hold-out fits'
    split: HeldOut
    squared: np.ndarray  # the chosen start's squared errors on the held-out measurements
    video: jax.Array  # the chosen start's fit to the kept measurements


def choose_start(
    op,
    y,
    candidates: dict[str, Start],
    max_iter: int,
    data_terms=None,
    extra=(),
    challengers: tuple[str, ...] = (),
) -> StartChoice:
    """The name of the candidate whose GAP run on the kept measurements best predicts the
    held-out ones, and what was scored. A challenger replaces the best of the others only where
    it predicts better beyond CHALLENGER_SE standard errors of the paired difference in squared
    error."""
    split = held_out_split(y, data_terms)
    scores, squared, videos, seconds = {}, {}, {}, 0.0
    for name, start in candidates.items():
        t0 = time.perf_counter()
        x, _ = fit_start(op, y, start, max_iter, split.fit_terms, extra)
        videos[name] = x
        predicted = np.asarray(op.forward(x), np.float64)
        squared[name] = (predicted[split.held] - np.asarray(y, np.float64)[split.held]) ** 2
        scores[name] = float(relative_misfit(op.forward(x), y, split.weights))
        seconds += time.perf_counter() - t0
    base = [name for name in candidates if name not in challengers]
    chosen = min(base, key=scores.get)
    beaten = {
        name: scores[name]
        for name in challengers
        if paired_z(squared[name], squared[chosen]) < -CHALLENGER_SE
    }
    if beaten:
        chosen = min(beaten, key=beaten.get)
    challenge = (
        f"; {', '.join(challengers)} only where it predicts them better than the best of the "
        f"others by more than {CHALLENGER_SE:g} standard error of the paired difference"
        if challengers
        else ""
    )
    report = {
        "start": chosen,
        "start_scores": scores,
        "start_reason": (
            f"auto: of {', '.join(base)}, the GAP start whose fit ({max_iter} "
            f"iterations, the central {y.shape[-2]}x{y.shape[-1]} window) to all but "
            f"{split.count} randomly held-out measurements "
            f"({HELD_OUT_FRACTION:.0%}) predicts them best (relative misfit){challenge}"
        ),
    }
    return StartChoice(chosen, report, seconds, split, squared[chosen], videos[chosen])
