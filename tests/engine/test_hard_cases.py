"""Hard cases: each converges to a bounded error or stops with a clear error; none returns
NaN/Inf or hangs."""

import numpy as np
import pytest

import engine
from api_schemas import InputProblem
from engine import runtime
from engine.errors import SolverDiverged
from engine.operators import Matrix
from engine.priors import L1
from engine.solvers import cg_normal, fista, lsqr, run_iterations
from scenes import simulate_coded_exposure
from tests.marks import slow

runtime.configure()
SPEC = {"model": {"system": "coded_exposure"}}


def _coded(recon=None, **capture_args):
    capture = simulate_coded_exposure(height=32, width=32, seed=5, **capture_args)
    return capture, engine.reconstruct(
        {**SPEC, "recon": {"data_scale": 255.0, **(recon or {})}}, capture
    )


@slow
def test_duplicated_mask_frames_are_rank_deficient_but_finite() -> None:
    capture = simulate_coded_exposure(height=32, width=32, seed=5)
    mask = capture["mask"].copy()
    mask[4:] = mask[:4]  # sub-frames 4..7 coded exactly like 0..3
    video = capture["ground_truth"].reshape(2, 8, 32, 32)
    inputs = {
        "measurements": (video * mask[None]).sum(1),
        "mask": mask,
        "ground_truth": capture["ground_truth"],
    }
    result = engine.reconstruct({**SPEC, "recon": {"data_scale": 255.0}}, inputs)
    assert np.all(np.isfinite(result.array))
    assert result.report.metrics.psnr > 18.7  # measured 19.7 dB; full-rank masks give 23.6


@slow
def test_compression_one_in_sixteen() -> None:
    _, result = _coded(frames_per_snapshot=16, snapshots=1)
    assert result.array.shape == (16, 32, 32)
    assert np.all(np.isfinite(result.array))
    assert result.report.metrics.psnr > 19.9  # measured 20.9 dB


@pytest.mark.parametrize("noise", [0.0, 0.01, 0.05, 0.10])
def test_noise_up_to_ten_percent_of_the_signal_rms(noise: float) -> None:
    _, result = _coded(noise_rms=noise)
    assert np.all(np.isfinite(result.array))
    # measured 23.6 / 23.5 / 21.6 / 18.8 dB from 0 to 10% noise
    assert result.report.metrics.psnr > {0.0: 22.6, 0.01: 22.5, 0.05: 20.6, 0.10: 17.8}[noise]


@pytest.mark.parametrize("weight", [0.0, 1e6])
def test_extreme_regularisation_weights(weight: float) -> None:
    _, result = _coded({"weight": weight})
    assert np.all(np.isfinite(result.array))
    # GAP keeps fitting the data whatever the prior does (measured 4e-8 and 6e-3); weight 0 is
    # no prior at all (8.5 dB), 1e6 a very flat video (21.4 dB), both finite
    assert result.report.residual < 0.05


def test_float16_inputs() -> None:
    capture = simulate_coded_exposure(height=32, width=32, seed=5)
    inputs = {
        "measurements": capture["measurements"].astype(np.float16),
        "mask": capture["mask"].astype(np.float16),
        "ground_truth": capture["ground_truth"],
    }
    result = engine.reconstruct({**SPEC, "recon": {"data_scale": 255.0}}, inputs)
    assert result.array.dtype == np.float32
    assert result.report.metrics.psnr > 22.6  # measured 23.6 dB, as from float32 inputs


def test_inf_is_refused_with_role_and_index() -> None:
    capture = simulate_coded_exposure(height=16, width=16)
    mask = capture["mask"].copy()
    mask[2, 7, 1] = np.inf
    with pytest.raises(InputProblem) as err:
        engine.reconstruct(SPEC, {"measurements": capture["measurements"], "mask": mask})
    assert err.value.detail.startswith("mask contains inf at index [2, 7, 1]")


def _ill_conditioned(condition: float, n: int = 40, seed: int = 0):
    rng = np.random.default_rng(seed)
    u, _ = np.linalg.qr(rng.standard_normal((n, n)))
    v, _ = np.linalg.qr(rng.standard_normal((n, n)))
    s = np.logspace(0, -np.log10(condition), n)
    return (u * s) @ v.T


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("solver", ["lsqr", "cg", "fista"])
def test_dense_matrix_with_condition_number_1e8(solver: str, dtype) -> None:
    a64 = _ill_conditioned(1e8)
    assert np.linalg.cond(a64) == pytest.approx(1e8, rel=0.01)
    a = a64.astype(dtype)
    x_true = np.random.default_rng(1).standard_normal(40)
    y = (a.astype(np.float64) @ x_true).astype(dtype)
    op = Matrix(a)
    if solver == "lsqr":
        x, trace = lsqr(op, y, max_iter=400, tol=1e-12)
    elif solver == "cg":
        x, trace = cg_normal(op, y, max_iter=400, tol=1e-12)
    else:
        x, trace = fista(op, y, L1(1e-6), max_iter=400)
    x = np.asarray(x)
    assert np.all(np.isfinite(x))
    residual = np.linalg.norm(a.astype(np.float64) @ x - y) / np.linalg.norm(y)
    # measured (float32, float64): lsqr 1.1e-5, 1.9e-7; cg 2.3e-3, 3.3e-7; fista 5.2e-3 both
    # (400 first-order steps cannot resolve the 1e-8 directions: a bounded, honest misfit)
    bound = {"lsqr": (1e-4, 2e-6), "cg": (1e-2, 3e-6), "fista": (2e-2, 2e-2)}[solver]
    assert residual < bound[0 if dtype == np.float32 else 1]
    assert trace.stop_reason


def test_duplicated_rows_in_a_dense_matrix() -> None:
    rng = np.random.default_rng(2)
    a = rng.standard_normal((30, 50))
    a[15:] = a[:15]  # every measurement taken twice
    x_true = np.zeros(50)
    x_true[[3, 17, 40]] = [1.0, -2.0, 1.5]
    x, _ = lsqr(Matrix(a), a @ x_true, max_iter=300, tol=1e-12)
    assert np.all(np.isfinite(np.asarray(x)))
    assert np.linalg.norm(a @ np.asarray(x) - a @ x_true) < 1e-8


def test_divergence_is_detected_and_named() -> None:
    def explode(state, data):
        x = state * 1e30
        return x, jnp_norm(x), jnp_norm(x)

    from jax.numpy.linalg import norm as jnp_norm

    with pytest.raises(SolverDiverged) as err:
        run_iterations("exploding", explode, lambda s: s, np.ones(3, np.float32), None, max_iter=50)
    assert err.value.stage == "exploding"
    assert err.value.iteration <= 10
    assert "NaN or Inf" in str(err.value)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_one_bad_entry_of_the_iterate_is_detected_though_its_residual_is_finite(bad) -> None:
    """The loop reads a NaN or Inf anywhere in the iterate from its change's norm, not only
    from the residual the step reports."""
    import jax.numpy as jnp

    def spoil(state, data):
        x = state.at[1].set(jnp.where(state[0] > 3.0, bad, state[1])) + 1.0
        return x, jnp.asarray(0.5, x.dtype), jnp.asarray(0.0, x.dtype)

    with pytest.raises(SolverDiverged) as err:
        run_iterations("spoiling", spoil, lambda s: s, np.zeros(4, np.float32), None, max_iter=20)
    assert err.value.iteration == 5  # the fifth step, from x[0] = 4, is the first to spoil it
