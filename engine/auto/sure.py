"""Stein's unbiased risk estimate of a denoiser, its divergence by one Monte Carlo probe.

For z = s + n, n Gaussian with standard deviation sigma_p at pixel p (independent), and a
denoiser f, E ||f(z) - s||^2 over the pixels `where` is estimated without s by
||f(z) - z||^2 - sum sigma_p^2 + 2 sum sigma_p^2 df_p/dz_p; the last sum is taken along one
Gaussian probe b (supported on `where`) as sum sigma_p^2 b_p (f(z + eps b) - f(z))_p / eps.
The reading itself (f the identity) has risk sum sigma_p^2.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

PROBE_SEED = 0
PROBE_STEP = 1e-3  # of the image's peak: the finite difference along the probe


def sure_risk(
    denoise: Callable[[np.ndarray], np.ndarray],
    z: np.ndarray,
    where: np.ndarray,
    sigma: float | np.ndarray,
) -> tuple[float, np.ndarray]:
    """SURE of `denoise` at z over the pixels `where`, sigma a number or one per pixel:
    (risk, denoise(z))."""
    variance = np.broadcast_to(np.asarray(sigma, np.float64) ** 2, z.shape) * where
    probe = np.random.default_rng(PROBE_SEED).standard_normal(z.shape) * where
    step = PROBE_STEP * max(float(np.max(np.abs(z))), 1e-12)
    fz = np.asarray(denoise(z), np.float64)
    moved = np.asarray(denoise(z + step * probe), np.float64)
    divergence = float(np.sum(variance * probe * (moved - fz))) / step
    miss = float(np.sum(((fz - z) * where) ** 2))
    return miss - float(np.sum(variance)) + 2 * divergence, fz


def reading_risk(where: np.ndarray, sigma: float | np.ndarray) -> float:
    """SURE of keeping the reading as it is: the noise's own energy."""
    variance = np.broadcast_to(np.asarray(sigma, np.float64) ** 2, where.shape)
    return float(np.sum(variance * where))
