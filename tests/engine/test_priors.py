"""Each prox against a brute-force minimisation of step * f(u) + ||u - x||^2 / 2 on small inputs,
solved by a general convex solver (cvxpy with an interior-point method): the prox must reach the
brute-force optimum (objective within 1e-6) and agree with its minimiser."""

import cvxpy as cp
import jax
import numpy as np
import pytest

from engine import runtime
from engine.operators import DCT, FiniteDifference, Identity, Matrix, Wavelet
from engine.priors import L1, Box, NonNegative, SumOfPriors, Support, TotalVariation

runtime.configure()
STEP = 0.7


def _dense(op, shape) -> np.ndarray:
    jac = np.asarray(jax.jacfwd(op.forward)(np.zeros(shape)))
    return jac.reshape(-1, int(np.prod(shape)))


def _tv_expr(u, shape, ndim, isotropic, time_ratio=None):
    d = _dense(FiniteDifference(shape, ndim, np.float64), shape).reshape(ndim, -1, u.size)
    comps = [d[k] @ u for k in range(ndim)]
    if time_ratio is not None:  # axis 0 is time: its own L1, the spatial ones isotropic
        space = cp.sum(cp.norm(cp.vstack(comps[1:]), 2, axis=0))
        return time_ratio * cp.norm1(comps[0]) + space
    if isotropic:
        return cp.sum(cp.norm(cp.vstack(comps), 2, axis=0))
    return sum(cp.norm1(c) for c in comps)


def _solve(x, penalty, constraints=()):
    u = cp.Variable(x.size)
    problem = cp.Problem(
        cp.Minimize(0.5 * cp.sum_squares(u - x.ravel()) + STEP * penalty(u)),
        [c(u) for c in constraints],
    )
    problem.solve(solver=cp.CLARABEL)
    return u.value.reshape(x.shape), problem.value


def _objective(prior, u, x):
    return float(0.5 * np.sum((u - x) ** 2) + STEP * prior.value(jax.numpy.asarray(u)))


@pytest.mark.parametrize("transform", [None, "dct", "haar", "db2"])
def test_l1_in_a_transform(transform) -> None:
    x = np.random.default_rng(0).standard_normal((8, 8))
    op = {
        None: Identity((8, 8), np.float64),
        "dct": DCT((8, 8), 2, np.float64),
        "haar": Wavelet((8, 8), 2, "haar", dtype=np.float64),
        "db2": Wavelet((8, 8), 2, "db2", levels=1, dtype=np.float64),
    }[transform]
    prior = L1(0.4, None if transform is None else op)
    ours = np.asarray(prior.prox(x, STEP))
    w = _dense(op, (8, 8))
    brute, best = _solve(x, lambda u: 0.4 * cp.norm1(w @ u))
    assert _objective(prior, ours, x) <= best + 1e-6
    np.testing.assert_allclose(ours, brute, atol=1e-4)  # the interior point is the looser one


@pytest.mark.parametrize(
    ("shape", "ndim", "isotropic"),
    [
        ((10,), 1, True),
        ((5, 6), 2, False),
        ((5, 6), 2, True),
        ((3, 4, 4), 3, True),
        ((3, 4, 4), 3, False),
        ((2, 4, 5), 2, True),
    ],
)
def test_total_variation(shape, ndim, isotropic) -> None:
    x = np.random.default_rng(1).standard_normal(shape)
    prior = TotalVariation(0.3, ndim=ndim, isotropic=isotropic, iterations=3000)
    ours = np.asarray(prior.prox(x, STEP))
    brute, best = _solve(x, lambda u: 0.3 * _tv_expr(u, shape, ndim, isotropic))
    assert _objective(prior, ours, x) <= best + 1e-6
    np.testing.assert_allclose(ours, brute, atol=1e-4)


@pytest.mark.parametrize("time_ratio", [0.5, 4.0])
def test_total_variation_with_its_own_weight_in_time(time_ratio: float) -> None:
    shape = (4, 4, 5)
    x = np.random.default_rng(2).standard_normal(shape)
    prior = TotalVariation(0.3, ndim=3, iterations=3000, time_ratio=time_ratio)
    ours = np.asarray(prior.prox(x, STEP))
    brute, best = _solve(x, lambda u: 0.3 * _tv_expr(u, shape, 3, True, time_ratio))
    assert _objective(prior, ours, x) <= best + 1e-6
    np.testing.assert_allclose(ours, brute, atol=1e-4)


def test_time_ratio_is_refused_where_there_is_no_time_axis() -> None:
    with pytest.raises(ValueError, match="isotropic 3-D"):
        TotalVariation(0.3, ndim=2, time_ratio=4.0)


def test_indicators_are_projections() -> None:
    x = np.array([-2.0, -0.1, 0.0, 0.4, 3.0])
    np.testing.assert_array_equal(np.asarray(NonNegative().prox(x, STEP)), [0, 0, 0, 0.4, 3])
    np.testing.assert_array_equal(np.asarray(Box(-1, 1).prox(x, STEP)), [-1, -0.1, 0, 0.4, 1])
    support = np.array([True, False, True, False, True])
    np.testing.assert_array_equal(np.asarray(Support(support).prox(x, STEP)), [-2, 0, 0, 0, 3])
    assert float(NonNegative().value(x)) == np.inf
    assert float(NonNegative().value(np.abs(x))) == 0.0


def test_sum_of_l1_tv_and_nonnegativity() -> None:
    x = np.random.default_rng(2).standard_normal(12)
    prior = SumOfPriors(
        [L1(0.2), TotalVariation(0.3, ndim=1, iterations=300), NonNegative()], iterations=3000
    )
    ours = np.asarray(prior.prox(x, STEP))
    brute, best = _solve(
        x, lambda u: 0.2 * cp.norm1(u) + 0.3 * _tv_expr(u, (12,), 1, True), [lambda u: u >= 0]
    )
    assert np.all(ours >= 0)
    assert _objective(prior, ours, x) <= best + 1e-5
    np.testing.assert_allclose(ours, brute, atol=1e-3)


def test_sum_with_a_support_restriction() -> None:
    x = np.random.default_rng(4).standard_normal(10)
    support = np.arange(10) % 3 != 0
    prior = L1(0.1) + TotalVariation(0.2, ndim=1, iterations=300) + Support(support)
    ours = np.asarray(prior.prox(x, STEP))
    brute, best = _solve(
        x,
        lambda u: 0.1 * cp.norm1(u) + 0.2 * _tv_expr(u, (10,), 1, True),
        [lambda u: u[~support] == 0],
    )
    assert np.all(ours[~support] == 0)
    assert _objective(prior, ours, x) <= best + 1e-5
    np.testing.assert_allclose(ours, brute, atol=1e-3)


def test_l1_refuses_a_transform_without_a_closed_form() -> None:
    with pytest.raises(ValueError, match="orthonormal"):
        L1(1.0, Matrix(np.ones((2, 2))))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_priors_keep_the_working_precision(dtype) -> None:
    x = np.random.default_rng(3).standard_normal((4, 6)).astype(dtype)
    for prior in (
        L1(0.1),
        L1(0.1, Identity((4, 6), dtype)),
        TotalVariation(0.1),
        SumOfPriors([L1(0.1), NonNegative()], iterations=5),
    ):
        assert prior.prox(x, STEP).dtype == dtype
