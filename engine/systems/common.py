"""What every system hands back to `engine.reconstruct`, and the shared data-scale rule."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from engine.solvers.driver import Trace


@dataclass
class SystemOutcome:
    x: np.ndarray  # in the input's units
    trace: Trace
    residual: float  # ||A x - y|| / ||y||
    model: dict[str, Any]
    warnings: list[str] = field(default_factory=list)
    # further arrays a system hands back (written as <name>.npy beside the result)
    extras: dict[str, np.ndarray] = field(default_factory=dict)


def data_scale(
    requested: float | None, per_pixel_level: np.ndarray, observed: np.ndarray
) -> tuple[float, str]:
    """The value that maps to 1.0 internally, so one weight means the same at any bit depth.

    Estimated as the 99.9th percentile of a per-pixel estimate of the scene level (robust to a
    few hot pixels); a caller who knows the full scale (255 for 8-bit) should say so.
    """
    if requested is not None:
        return float(requested), "given by recon.data_scale"
    values = per_pixel_level[observed]
    level = float(np.percentile(values, 99.9)) if values.size else 0.0
    if not np.isfinite(level) or level <= 0:
        return 1.0, "measurements are all zero: no scale to estimate, 1.0 used"
    return level, "99.9th percentile of measurements / per-pixel code sum (scene peak estimate)"
