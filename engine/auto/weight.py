"""The regularisation weight by Morozov's discrepancy principle: the largest weight whose
solution still fits the data to the noise, ||A x_w - y|| = tau * sigma * sqrt(m).

The residual grows with the weight, so a bisection on log(weight) finds it; every trial is
kept for the report.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np


@dataclass
class DiscrepancyChoice:
    weight: float
    x: np.ndarray
    target_residual: float
    reason: str
    trials: list[tuple[float, float]] = field(default_factory=list)


def discrepancy_weight(
    solve: Callable[[float], np.ndarray],
    residual_norm: Callable[[np.ndarray], float],
    sigma: float,
    measurements: int,
    low: float,
    high: float,
    tau: float = 1.0,
    bisections: int = 14,
) -> DiscrepancyChoice:
    """Search [low, high] (both > 0) for the weight meeting the discrepancy target."""
    target = tau * sigma * math.sqrt(measurements)
    trials: list[tuple[float, float]] = []

    def trial(weight: float) -> tuple[np.ndarray, float]:
        x = solve(weight)
        r = residual_norm(x)
        trials.append((weight, r))
        return x, r

    x_low, r_low = trial(low)
    if r_low >= target:
        return DiscrepancyChoice(
            low,
            x_low,
            target,
            "even the smallest weight tried leaves a "
            f"residual {r_low:.3g} >= target {target:.3g}: smallest used",
            trials,
        )
    x_high, r_high = trial(high)
    if r_high <= target:
        return DiscrepancyChoice(
            high,
            x_high,
            target,
            "the largest weight tried still fits "
            f"within the noise (residual {r_high:.3g} <= {target:.3g})",
            trials,
        )
    lo, hi, best = math.log(low), math.log(high), (low, x_low)
    for _ in range(bisections):
        mid = (lo + hi) / 2
        x_mid, r_mid = trial(math.exp(mid))
        if r_mid <= target:
            lo, best = mid, (math.exp(mid), x_mid)
        else:
            hi = mid
    weight, x = best
    return DiscrepancyChoice(
        weight,
        x,
        target,
        f"discrepancy principle: largest weight with ||Ax - y|| <= {tau:g} * sigma * sqrt(m) "
        f"= {target:.3g} (sigma {sigma:.3g}, m {measurements})",
        trials,
    )
