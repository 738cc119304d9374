"""Automatic choices: the MAD noise estimate and the discrepancy-principle weight."""

import numpy as np
import pytest

from engine import runtime
from engine.auto import discrepancy_weight, estimate_noise_mad
from engine.operators import Matrix
from engine.priors import L1
from engine.solvers import fista

runtime.configure()


@pytest.mark.parametrize("sigma", [0.01, 0.1, 1.0])
def test_mad_finds_the_noise_on_a_smooth_image(sigma: float) -> None:
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:128, 0:128] / 128.0
    image = np.sin(3 * xx) + np.cos(2 * yy)
    noisy = image + rng.normal(0, sigma, image.shape)
    assert estimate_noise_mad(noisy) == pytest.approx(sigma, rel=0.1)


def test_mad_on_a_1d_signal() -> None:
    rng = np.random.default_rng(1)
    signal = np.sin(np.linspace(0, 4, 4096)) + rng.normal(0, 0.05, 4096)
    assert estimate_noise_mad(signal) == pytest.approx(0.05, rel=0.1)


def test_discrepancy_principle_fits_to_the_noise() -> None:
    rng = np.random.default_rng(2)
    m, n, sigma = 120, 256, 0.05
    a = rng.standard_normal((m, n)) / np.sqrt(m)
    x_true = np.zeros(n)
    x_true[rng.choice(n, 10, replace=False)] = rng.choice([-1, 1], 10)
    y = a @ x_true + rng.normal(0, sigma, m)
    op = Matrix(a)

    def solve(weight):
        return np.asarray(fista(op, y, L1(weight), max_iter=400, tol=1e-8)[0])

    choice = discrepancy_weight(
        solve,
        lambda x: float(np.linalg.norm(a @ x - y)),
        sigma,
        m,
        low=1e-5,
        high=float(np.max(np.abs(a.T @ y))),
    )
    residual = np.linalg.norm(a @ choice.x - y)
    assert residual <= choice.target_residual * 1.0001
    assert residual >= 0.9 * choice.target_residual  # the largest such weight, not a tiny one
    assert "discrepancy principle" in choice.reason
    assert np.linalg.norm(choice.x - x_true) / np.linalg.norm(x_true) < 0.35
    assert len(choice.trials) >= 5
