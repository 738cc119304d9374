"""Every registered operator passes the dot-product test <A x, y> == <x, A^T y>."""

import jax
import numpy as np
import pytest

from engine import runtime
from engine.operators import OPERATOR_REGISTRY

runtime.configure()
TOLERANCE = {np.float32: 1e-5, np.float64: 1e-12}


@pytest.mark.parametrize("dtype", [np.float32, np.float64], ids=["float32", "float64"])
@pytest.mark.parametrize("name", sorted(OPERATOR_REGISTRY))
def test_adjoint_matches_forward(name: str, dtype) -> None:
    rng = np.random.default_rng(7)
    op = OPERATOR_REGISTRY[name](rng, np.dtype(dtype))
    x = rng.standard_normal(op.in_shape).astype(dtype)
    y = rng.standard_normal(op.out_shape).astype(dtype)
    ax = op.forward(jax.numpy.asarray(x))
    aty = op.adjoint(jax.numpy.asarray(y))
    assert ax.shape == op.out_shape and ax.dtype == dtype
    assert aty.shape == op.in_shape and aty.dtype == dtype
    lhs = float(np.vdot(np.asarray(ax, np.float64), y))
    rhs = float(np.vdot(x, np.asarray(aty, np.float64)))
    assert abs(lhs - rhs) <= TOLERANCE[dtype] * max(abs(lhs), abs(rhs))


@pytest.mark.parametrize("name", sorted(OPERATOR_REGISTRY))
def test_power_iteration_finds_the_largest_singular_value(name: str) -> None:
    rng = np.random.default_rng(3)
    op = OPERATOR_REGISTRY[name](rng, np.dtype(np.float64))
    n = int(np.prod(op.in_shape))
    dense = np.stack(
        [
            np.asarray(op.forward(jax.numpy.asarray(e.reshape(op.in_shape)))).ravel()
            for e in np.eye(n)
        ],
        axis=1,
    )
    exact = np.linalg.norm(dense, 2) ** 2
    assert op.norm_squared(iterations=200) == pytest.approx(exact, rel=1e-6)
