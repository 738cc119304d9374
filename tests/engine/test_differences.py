"""engine.operators.differences: each boundary is the finite difference it says, and the exact
norm is the largest eigenvalue of D^T D (the step sizes of TV-ADMM and cs_3d rest on it)."""

from __future__ import annotations

import numpy as np
import pytest

from engine.operators.differences import FiniteDifference


def _dense(op: FiniteDifference) -> np.ndarray:
    n = int(np.prod(op.in_shape))
    cols = [np.asarray(op.forward(e.reshape(op.in_shape))).ravel() for e in np.eye(n)]
    return np.stack(cols, axis=1)


@pytest.mark.parametrize(
    "shape, axes",
    [((7,), (0,)), ((4, 5), (0, 1)), ((3, 5, 4, 2), (0, 1, 2)), ((2, 6, 5), (1, 2))],
)
@pytest.mark.parametrize("boundary", ["zero", "periodic", "valid"])
def test_exact_norm_is_the_largest_eigenvalue(shape, axes, boundary) -> None:
    op = FiniteDifference(shape, dtype=np.float64, axes=axes, boundary=boundary)
    d = _dense(op)
    assert op.exact_norm_sq() == pytest.approx(np.linalg.eigvalsh(d.T @ d).max(), rel=1e-9)


def test_each_boundary_is_the_difference_it_names() -> None:
    x = np.random.default_rng(0).normal(size=(4, 6))
    zero = FiniteDifference(x.shape, 2, np.float64).forward(x)
    np.testing.assert_allclose(zero[0, :-1], np.diff(x, axis=0))
    np.testing.assert_array_equal(zero[0, -1], 0.0)
    np.testing.assert_allclose(zero[1, :, :-1], np.diff(x, axis=1))
    np.testing.assert_array_equal(zero[1, :, -1], 0.0)
    periodic = FiniteDifference(x.shape, 2, np.float64, boundary="periodic").forward(x)
    np.testing.assert_allclose(periodic[0], np.roll(x, -1, axis=0) - x)
    np.testing.assert_allclose(periodic[1], np.roll(x, -1, axis=1) - x)
    valid = FiniteDifference(x.shape, 2, np.float64, boundary="valid")
    parts = valid.parts(x)
    np.testing.assert_allclose(parts[0], np.diff(x, axis=0))
    np.testing.assert_allclose(parts[1], np.diff(x, axis=1))
    assert valid.out_shape == (3 * 6 + 4 * 5,)


def test_refuses_an_unknown_boundary_and_an_ambiguous_axis_choice() -> None:
    with pytest.raises(ValueError, match="boundary 'reflect' is not one of zero, periodic, valid"):
        FiniteDifference((4, 4), 2, boundary="reflect")
    with pytest.raises(ValueError, match="not both"):
        FiniteDifference((4, 4), 2, axes=(0,))
