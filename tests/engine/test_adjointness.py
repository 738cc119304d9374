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
    ax = jax.jit(op.forward)(jax.numpy.asarray(x))
    aty = jax.jit(op.adjoint)(jax.numpy.asarray(y))
    assert ax.shape == op.out_shape and ax.dtype == dtype
    assert aty.shape == op.in_shape and aty.dtype == dtype
    lhs = float(np.vdot(np.asarray(ax, np.float64), y))
    rhs = float(np.vdot(x, np.asarray(aty, np.float64)))
    # relative to the size of the terms, so a near-zero inner product is no excuse either way
    scale = np.linalg.norm(np.asarray(ax, np.float64)) * np.linalg.norm(y)
    assert abs(lhs - rhs) <= TOLERANCE[dtype] * scale


@pytest.mark.parametrize("name", ["matrix", "composed", "stacked", "coded_exposure"])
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
    assert op.norm_squared() == pytest.approx(exact, rel=1e-4)


@pytest.mark.parametrize(
    "name", ["dct_1d", "dct_2d", "dct_3d", "wavelet_haar_2d", "wavelet_db4_2d", "wavelet_db2_3d"]
)
def test_orthonormal_transforms_preserve_norm_and_invert(name: str) -> None:
    rng = np.random.default_rng(5)
    op = OPERATOR_REGISTRY[name](rng, np.dtype(np.float64))
    x = rng.standard_normal(op.in_shape)
    wx = jax.jit(op.forward)(x)
    assert float(np.linalg.norm(wx)) == pytest.approx(float(np.linalg.norm(x)), rel=1e-12)
    np.testing.assert_allclose(np.asarray(jax.jit(op.adjoint)(wx)), x, atol=1e-12)


@pytest.mark.parametrize("moments", [1, 2, 3, 4])
def test_daubechies_filters_are_orthonormal_with_vanishing_moments(moments: int) -> None:
    from engine.operators import daubechies_lowpass

    h = daubechies_lowpass(moments)
    assert len(h) == 2 * moments
    assert h.sum() == pytest.approx(np.sqrt(2))
    for shift in range(moments):  # orthogonal to its own even shifts
        expected = 1.0 if shift == 0 else 0.0
        assert np.dot(h[2 * shift :], h[: len(h) - 2 * shift]) == pytest.approx(expected, abs=1e-12)
    g = h[::-1] * (-1.0) ** np.arange(len(h))
    k = np.arange(len(h))
    for p in range(moments):  # the high-pass filter kills polynomials of degree < N
        assert np.dot(g, k**p) == pytest.approx(0.0, abs=1e-9)


def test_every_operator_module_registers_a_sample() -> None:
    """A forward model outside the registry gets no adjointness test: every module of
    engine.operators (but the algebra's own) registers at least one operator."""
    import pkgutil

    import engine.operators as package

    registering = {factory.__module__.rsplit(".", 1)[-1] for factory in OPERATOR_REGISTRY.values()}
    modules = {m.name for m in pkgutil.iter_modules(package.__path__)}
    assert modules - registering == set()
