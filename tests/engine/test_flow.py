"""Optical flow recovers known translations of a smooth texture."""

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter, shift

from engine import runtime
from engine.flow import flow, warp

runtime.configure()


def _texture(seed=0, size=64):
    return gaussian_filter(np.random.default_rng(seed).random((size, size)), 2.0)


@pytest.mark.parametrize(("du", "dv"), [(1.5, -0.7), (0.0, 0.0), (-3.0, 2.0)])
def test_translation_is_recovered(du: float, dv: float) -> None:
    i0 = _texture()
    i1 = shift(i0, (dv, du), order=3, mode="nearest")  # i1(r + dv, c + du) = i0(r, c)
    u, v = flow(i0, i1)
    inner = (slice(12, -12), slice(12, -12))
    assert np.median(np.asarray(u)[inner]) == pytest.approx(du, abs=0.1)
    assert np.median(np.asarray(v)[inner]) == pytest.approx(dv, abs=0.1)


def test_warping_by_the_flow_aligns_the_frames() -> None:
    i0 = _texture(1)
    i1 = shift(i0, (1.0, 2.0), order=3, mode="nearest")
    u, v = flow(i0, i1)
    aligned = np.asarray(warp(i1, u, v))
    inner = (slice(8, -8), slice(8, -8))
    assert np.abs(aligned - i0)[inner].mean() < 0.1 * np.abs(i1 - i0)[inner].mean()


def test_float32_flow_is_finite_on_flat_frames() -> None:
    flat = np.full((32, 32), 0.5, np.float32)
    u, v = flow(flat, flat)
    for field in (u, v):
        assert field.dtype == np.float32 and np.all(np.asarray(field) == 0)
