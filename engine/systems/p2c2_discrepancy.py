"""p2c2 given recon.noise_sigma: how long each GAP run is, by the discrepancy principle.

Accelerated GAP ends at an exact fit of the measurements, their noise included, and on still
and smooth scenes that fit is the noise: a smooth still member at 1 % noise (zoo seed 300)
comes back at 45.5 dB after runs of 5 iterations and 42.2 dB after 40, below the upsampled
reading's 42.8. The hold-out cannot see this: it predicts a random tenth of the coarse pixels
from the fit to the others, whose noise is independent of theirs, so fitting that noise costs
the held-out score nothing, and it kept 40 there.

Given the noise level, a run goes on only while its fit still misses the measurements by more
than the noise: the pipeline (engine.systems.p2c2.run_pipeline) runs the shortest of
RUN_LENGTHS whose relative residual over the linear measurements is at most
sigma sqrt(m) / ||y|| (m of them), found by bisection over RUN_LENGTHS since the residual falls
as the runs grow; where even the longest misses by more, the longest. The hold-out then only
chooses between that length, the non-local rounds after it and the panning image.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import numpy as np

RUN_LENGTHS = (1, 2, 3, 5, 7, 10, 15, 20, 30, 40)  # GAP iterations a run


def noise_target(y: jax.Array, linear: np.ndarray, sigma: float) -> float:
    """The relative residual ||A x - y|| / ||y|| over the linear measurements at which a fit
    misses them by the noise alone: sigma sqrt(m) / ||y||, sigma on y's scale."""
    values = np.asarray(y, np.float64)[linear]
    norm = float(np.sqrt(np.sum(values**2)))
    return sigma * float(np.sqrt(values.size)) / max(norm, 1e-30)


def discrepancy_length(
    residual_after: Callable[[int], float], target: float
) -> tuple[int, dict[int, float]]:
    """The shortest of RUN_LENGTHS whose residual (residual_after(length): the relative
    residual of the pipeline run at that length) is at most `target`, by bisection, and the
    residuals it measured; the longest when none is."""
    measured: dict[int, float] = {}

    def fits(index: int) -> bool:
        length = RUN_LENGTHS[index]
        if length not in measured:
            measured[length] = float(residual_after(length))
        return measured[length] <= target

    low, high = 0, len(RUN_LENGTHS) - 1
    if not fits(high):
        return RUN_LENGTHS[high], measured
    while low < high:  # invariant: RUN_LENGTHS[high] fits
        middle = (low + high) // 2
        if fits(middle):
            high = middle
        else:
            low = middle + 1
    return RUN_LENGTHS[high], measured


def discrepancy_reason(length: int, target: float, measured: dict[int, float]) -> str:
    tried = ", ".join(f"{n}: {r:.4g}" for n, r in sorted(measured.items()))
    if measured.get(length, np.inf) > target:
        return (
            f"recon.noise_sigma given: even runs of {length} GAP iterations miss the "
            f"measurements by more than the noise (relative residual above {target:.4g}; "
            f"{tried}), so the longest"
        )
    return (
        f"recon.noise_sigma given: the shortest runs whose fit misses the measurements by no "
        f"more than the noise (relative residual at most {target:.4g}, the discrepancy "
        f"principle; by length: {tried}); longer runs fit the noise"
    )
