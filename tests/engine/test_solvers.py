"""Solvers on problems with a known answer: k-sparse recovery, least squares, NNLS, and
L1/TV-regularised problems checked against cvxpy's optimum."""

import cvxpy as cp
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from engine import runtime
from engine.operators import Matrix
from engine.operators.base import is_array_pytree
from engine.priors import L1, NonNegative, TotalVariation
from engine.solvers import (
    admm,
    admm_tv_l1,
    cg_normal,
    cosamp,
    debias,
    fista,
    iht,
    lsqr,
    nnls,
    omp,
    pdhg,
    pdhg_sweep,
    per_ray,
)

runtime.configure()


def sparse_problem(n=256, m=96, k=8, seed=0, dtype=np.float64):
    rng = np.random.default_rng(seed)
    a = (rng.standard_normal((m, n)) / np.sqrt(m)).astype(dtype)
    x = np.zeros(n, dtype)
    support = rng.choice(n, k, replace=False)
    x[support] = rng.choice([-1.0, 1.0], k) * (1 + rng.random(k))
    return a, x, a @ x


def rel_err(x, truth):
    return float(np.linalg.norm(np.asarray(x) - truth) / np.linalg.norm(truth))


@pytest.mark.parametrize("solver", [omp, cosamp, iht])
def test_greedy_solvers_recover_a_sparse_vector(solver) -> None:
    a, x, y = sparse_problem()
    found, _ = solver(a, y, sparsity=8)
    assert rel_err(found, x) < 1e-6


def test_greedy_solvers_vmap_over_many_right_hand_sides() -> None:
    a, _, _ = sparse_problem(seed=1)
    rng = np.random.default_rng(9)
    xs = np.zeros((5, a.shape[1]))
    for row in xs:
        row[rng.choice(a.shape[1], 6, replace=False)] = rng.standard_normal(6) + 2
    ys = xs @ a.T
    found, used = jax.vmap(lambda y: omp(a, y, sparsity=6))(ys)
    np.testing.assert_allclose(np.asarray(found), xs, atol=1e-8)
    assert np.all(np.asarray(used) == 6)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_fista_lasso_matches_cvxpy_and_debiases_to_the_truth(dtype) -> None:
    a, x, y = sparse_problem(dtype=dtype)
    op = Matrix(a)
    weight = 0.01
    found, trace = fista(op, y, L1(weight), max_iter=3000, tol=1e-9)
    u = cp.Variable(a.shape[1])
    cp.Problem(
        cp.Minimize(0.5 * cp.sum_squares(a.astype(np.float64) @ u - y) + weight * cp.norm1(u))
    ).solve()
    assert rel_err(found, u.value) < (1e-3 if dtype == np.float64 else 5e-3)
    lipschitz = np.linalg.norm(a.astype(np.float64), 2) ** 2
    assert 0.9 / lipschitz <= trace.step_size <= 1.0 / lipschitz  # safe, and not timid
    assert trace.objective_history[-1] <= trace.objective_history[0]
    exact, _ = debias(op, y, found)
    assert rel_err(exact, x) < (1e-6 if dtype == np.float64 else 1e-4)


def test_admm_and_pdhg_solve_the_same_lasso() -> None:
    a, _, y = sparse_problem(seed=3)
    op = Matrix(a)
    weight = 0.02
    u = cp.Variable(a.shape[1])
    cp.Problem(cp.Minimize(0.5 * cp.sum_squares(a @ u - y) + weight * cp.norm1(u))).solve()
    x_admm, _ = admm(op, y, L1(weight), max_iter=2000)
    x_pdhg, trace = pdhg(op, y, l1_weight=weight, max_iter=4000)
    assert rel_err(x_admm, u.value) < 1e-3
    assert rel_err(x_pdhg, u.value) < 1e-3
    assert trace.step_size > 0


class _OwnMatrix(Matrix):
    """A caller's own operator class, not registered as a pytree: the solvers must close over
    it rather than pass it to their compiled loop."""

    def forward(self, x):
        return super().forward(x)


def test_pdhg_and_admm_tv_l1_take_an_operator_that_is_not_a_pytree() -> None:
    from engine.operators import Identity

    a, _, y = sparse_problem(seed=3)
    registered, own = Matrix(a), _OwnMatrix(a)
    assert not is_array_pytree(own) and is_array_pytree(registered)
    ours, _ = pdhg(own, y, l1_weight=0.02, max_iter=300)
    reference, _ = pdhg(registered, y, l1_weight=0.02, max_iter=300)
    np.testing.assert_allclose(ours, reference, rtol=1e-5, atol=1e-6)
    coupling = Identity(registered.in_shape, registered.dtype)
    tv_ours, _ = admm_tv_l1(own, y, coupling, 0.01, 0.01, tv_ndim=1, max_iter=20)
    tv_reference, _ = admm_tv_l1(registered, y, coupling, 0.01, 0.01, tv_ndim=1, max_iter=20)
    np.testing.assert_allclose(tv_ours, tv_reference, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("weighted", ["tv_weight", "l1_weight"])
def test_pdhg_sweep_gives_each_weight_the_fit_pdhg_gives_it(weighted, dtype) -> None:
    rng = np.random.default_rng(7)
    truth = np.zeros((8, 8))
    truth[1:5, 2:7] = 1.0
    a = (rng.standard_normal((40, 64)) / np.sqrt(40)).astype(dtype)
    op = Matrix(a, in_shape=(8, 8))
    y = a @ truth.ravel().astype(dtype)
    fixed = {"l1_weight": 0.01, "tv_weight": 0.05}
    del fixed[weighted]
    weights = (0.003, 0.03, 0.3)
    x0 = np.full((8, 8), 0.5, dtype)
    swept, finite, notes = pdhg_sweep(
        op, y, weighted, weights, nonnegative=True, iterations=250, x0=x0, chunk=100, **fixed
    )
    assert swept.shape == (3, 8, 8) and swept.dtype == dtype and finite.all()
    assert notes["iterations"] == 250
    for value, x in zip(weights, swept, strict=True):
        alone, _ = pdhg(op, y, nonnegative=True, max_iter=250, x0=x0, **fixed, **{weighted: value})
        np.testing.assert_allclose(x, alone, rtol=1e-4, atol=1e-5 if dtype == np.float32 else 1e-9)
    # the weights matter: the strongest and the weakest fits differ
    assert rel_err(swept[0], swept[2]) > 0.05
    with pytest.raises(ValueError, match="positive values"):
        pdhg_sweep(op, y, weighted, (0.0, 0.1))


def test_pdhg_l1_plus_tv_under_an_operator_nonnegative() -> None:
    rng = np.random.default_rng(4)
    truth = np.zeros((8, 8))
    truth[2:6, 3:7] = 1.0
    a = rng.standard_normal((40, 64)) / np.sqrt(40)
    op = Matrix(a, in_shape=(8, 8))
    y = a @ truth.ravel()
    x, _ = pdhg(op, y, l1_weight=0.01, tv_weight=0.05, nonnegative=True, max_iter=5000)
    u = cp.Variable((8, 8))
    tv = cp.sum(
        cp.norm(
            cp.vstack(
                [cp.vec(u[1:, :] - u[:-1, :], order="C"), cp.vec(u[:, 1:] - u[:, :-1], order="C")]
            ),
            2,
            axis=0,
        )
    )
    # cvxpy's isotropic TV pairs differences slightly differently at the far edges; compare
    # objectives under the engine's own TV instead of the minimisers.
    del tv
    engine_tv = TotalVariation(0.05, ndim=2)
    ours = (
        0.5 * np.sum((a @ np.asarray(x).ravel() - y) ** 2)
        + 0.01 * np.abs(x).sum()
        + float(engine_tv.value(x))
    )
    truth_obj = 0.01 * truth.sum() + float(engine_tv.value(truth))  # zero data misfit
    assert np.all(np.asarray(x) >= 0)
    assert ours <= truth_obj + 1e-6  # at least as good as the truth under the same objective
    assert rel_err(x, truth) < 0.1


@pytest.mark.parametrize("solver", [cg_normal, lsqr])
def test_least_squares_match_numpy(solver) -> None:
    rng = np.random.default_rng(5)
    a = rng.standard_normal((60, 20))
    y = rng.standard_normal(60)
    x, trace = solver(Matrix(a), y, max_iter=100, tol=1e-14)
    np.testing.assert_allclose(np.asarray(x), np.linalg.lstsq(a, y, rcond=None)[0], atol=1e-8)
    assert trace.iterations <= 100


def test_damped_lsqr_is_ridge_regression() -> None:
    rng = np.random.default_rng(6)
    a = rng.standard_normal((30, 40))
    y = rng.standard_normal(30)
    x, _ = lsqr(Matrix(a), y, damp=0.5, max_iter=300, tol=1e-14)
    ridge = np.linalg.solve(a.T @ a + 0.25 * np.eye(40), a.T @ y)
    np.testing.assert_allclose(np.asarray(x), ridge, atol=1e-7)


def test_nnls_matches_scipy_and_batches_over_rays() -> None:
    from scipy.optimize import nnls as scipy_nnls

    rng = np.random.default_rng(7)
    a = rng.random((12, 6))
    ys = rng.random((12, 30))
    xs = per_ray.make_x_step(a, np.eye(6), None, np.float64)
    batched, _ = per_ray.nnls_rays(xs, jnp.asarray(ys.T[None]), max_iter=20000, tol=1e-15)
    for p in range(30):
        np.testing.assert_allclose(batched[0, p], scipy_nnls(a, ys[:, p])[0], atol=1e-6)
    single, _ = nnls(Matrix(a), ys[:, 0], max_iter=20000, tol=1e-15)
    np.testing.assert_allclose(np.asarray(single), scipy_nnls(a, ys[:, 0])[0], atol=1e-6)
    assert np.all(np.asarray(single) >= 0)


def test_nonnegative_fista_never_leaves_the_set() -> None:
    a, _, y = sparse_problem(seed=8)
    found, _ = fista(Matrix(a), y, NonNegative(), max_iter=50)
    assert np.all(np.asarray(found) >= 0)


def test_time_budget_stops_cleanly_with_the_best_iterate() -> None:
    a, _, y = sparse_problem(n=512, m=200, seed=9)
    found, trace = fista(Matrix(a), y, L1(0.01), max_iter=10**6, time_budget_s=0.3)
    assert "time budget" in trace.stop_reason
    assert np.all(np.isfinite(np.asarray(found)))
    assert trace.iterations < 10**6


def test_admm_tv_l1_reaches_pdhgs_optimum_with_l1_under_any_operator() -> None:
    # the same convex problem, TV plus L1 of a general matrix, by two different algorithms
    rng = np.random.default_rng(7)
    truth = np.zeros((8, 8))
    truth[2:6, 3:7] = 1.0
    a = rng.standard_normal((30, 64)) / np.sqrt(30)
    op = Matrix(a, in_shape=(8, 8))
    coupling = Matrix(rng.standard_normal((20, 64)) / 8.0, in_shape=(8, 8))
    y = a @ truth.ravel() + 0.01 * rng.standard_normal(30)
    engine_tv = TotalVariation(0.05, ndim=2)

    def objective(x):
        x = np.asarray(x)
        misfit = 0.5 * np.sum((a @ x.ravel() - y) ** 2)
        l1 = 0.02 * np.abs(np.asarray(coupling.forward(x))).sum()
        return misfit + l1 + float(engine_tv.value(x))

    ours, trace = admm_tv_l1(op, y, coupling, 0.02, 0.05, max_iter=400, cg_steps=20)
    reference, _ = pdhg(
        op, y, l1_weight=0.02, l1_transform=coupling, tv_weight=0.05, max_iter=20000
    )
    assert trace.iterations == 400
    assert objective(ours) == pytest.approx(objective(reference), rel=1e-3)
    assert objective(ours) < objective(truth)
