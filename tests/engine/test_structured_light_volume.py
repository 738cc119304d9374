"""structured_light cs_3d: the volume as one problem (engine.solvers.volume_admm): at the
optimum of its own objective, equal to per-ray cs_both without coupling, better than per-ray
cs_both and least squares on a family of media, and with the options the other methods have."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import engine
from engine import runtime
from engine.operators.differences import FiniteDifference
from engine.solvers import per_ray
from engine.solvers.volume_admm import VolumeWeights, volume_admm
from engine.systems.structured_light import to_rays, to_volume
from scenes.structured_light import smoke_volume, stripe_patterns

PRECISIONS = ["float32", "float64"]


def _capture(size: int, depth: int, m: int, seed: int, radius=(0.1, 0.3), puffs=8) -> dict:
    rng = np.random.default_rng(seed)
    truth = smoke_volume(depth, size, size, rng, puffs=puffs, radius=radius)[0]
    patterns = stripe_patterns(m, depth, rng)
    return {
        "measurements": np.einsum("kd,dhw->khw", patterns, truth),
        "patterns": patterns,
        "ground_truth": truth,
    }


def _objective(x: np.ndarray, weights: VolumeWeights) -> float:
    """The cs_3d objective of a (D, H, W) volume."""
    return float(
        weights.value * x.sum()
        + weights.along * np.abs(np.diff(x, axis=0)).sum()
        + weights.across * (np.abs(np.diff(x, axis=1)).sum() + np.abs(np.diff(x, axis=2)).sum())
    )


def _rays(capture: dict, dtype) -> jnp.ndarray:
    meas = capture["measurements"]
    m, h, w = meas.shape
    return jnp.asarray(meas.transpose(1, 2, 0).reshape(1, h * w, m), dtype)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_without_coupling_it_is_per_ray_cs_both(precision: str) -> None:
    runtime.configure()
    dtype = runtime.real_dtype(precision)
    capture = _capture(8, 24, 6, seed=0)
    b, patterns = _rays(capture, dtype), capture["patterns"]
    depth = patterns.shape[1]
    x, _ = volume_admm(patterns, None, b, (8, 8), VolumeWeights(1.0, 1.0, 0.0), 3000, None)
    xs = per_ray.make_x_step(patterns, np.eye(depth) + per_ray.depth_gram(depth), None, dtype, b)
    ref, _ = per_ray.cs_admm(xs, b, per_ray.CsWeights(1.0, 1.0), 3000, None)
    shape = (1, depth, 8, 8)
    weights = VolumeWeights(1.0, 1.0, 0.0)
    ours = _objective(to_volume(np.asarray(x, np.float64), shape)[0], weights)
    theirs = _objective(to_volume(np.asarray(ref, np.float64), shape)[0], weights)
    np.testing.assert_allclose(ours, theirs, rtol=2e-3)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_coupled_solution_is_feasible_and_beats_every_per_ray_one_on_its_objective(
    precision: str,
) -> None:
    runtime.configure()
    dtype = runtime.real_dtype(precision)
    capture = _capture(10, 24, 8, seed=1)
    b, patterns = _rays(capture, dtype), capture["patterns"]
    depth = patterns.shape[1]
    weights = VolumeWeights(1.0, 1.0, 0.5)
    x, trace = volume_admm(patterns, None, b, (10, 10), weights, 3000, None)
    x = np.asarray(x, np.float64)
    assert x.min() >= 0
    data = np.asarray(b[0], np.float64)
    np.testing.assert_allclose(x[0] @ patterns.T, data, atol=3e-3 * np.abs(data).max())
    xs = per_ray.make_x_step(patterns, np.eye(depth) + per_ray.depth_gram(depth), None, dtype, b)
    per_ray_x, _ = per_ray.cs_admm(xs, b, per_ray.CsWeights(1.0, 1.0), 3000, None)
    shape = (1, depth, 10, 10)
    coupled = _objective(to_volume(x, shape)[0], weights)
    # per-ray cs_both and the truth are feasible points of the same problem: the optimum is
    # below both
    alone = _objective(to_volume(np.asarray(per_ray_x, np.float64), shape)[0], weights)
    truth = _objective(capture["ground_truth"], weights)
    assert coupled < alone
    assert coupled < truth * (1 + 1e-3)
    coupling = FiniteDifference((1, 10, 10, 24), axes=(1, 2), boundary="valid")
    assert trace.notes["coupling_norm_sq"] == pytest.approx(coupling.exact_norm_sq())


def test_cs_3d_beats_least_squares_and_cs_both_on_every_member() -> None:
    # measured NRMSE (16 x 16 rays, D = 32, m = 8, large puffs, seeds 0-2): min-norm least
    # squares 0.657 / 0.546 / 0.785, per-ray cs_gradient 0.282 / 0.242 / 0.308, per-ray cs_both
    # 0.270 / 0.223 / 0.684, cs_3d 0.257 / 0.217 / 0.353. Not below cs_gradient on every
    # member (seed 2); bench.structured_light_zoo measures where it is
    for seed in (0, 1, 2):
        capture = _capture(16, 32, 8, seed=seed)
        spec = {"model": {"system": "structured_light", "method": "cs_3d"}}
        coupled = engine.reconstruct(spec, capture)
        errors = {}
        for method in ("ls", "cs_both"):
            spec["model"]["method"] = method
            errors[method] = engine.reconstruct(spec, capture).report.metrics.nrmse
        model = coupled.report.model
        assert model["method"] == "cs_3d"
        assert 0 < model["across_weight"] <= 4
        assert "along rays" in model["across_weight_reason"]
        assert coupled.array.min() >= 0
        assert coupled.report.metrics.nrmse < errors["cs_both"]
        assert coupled.report.metrics.nrmse < 0.55 * errors["ls"]


def test_cs_3d_takes_attenuation_time_and_noise() -> None:
    from scenes import simulate_structured_light

    capture = simulate_structured_light(
        depth=24,
        height=10,
        width=10,
        patterns=8,
        frames=3,
        drift=0.25,
        sigma_t=0.3,
        seed=2,
        noise=0.005,
    )
    sigma = 0.005 * float(np.abs(capture["measurements"]).max())
    spec = {
        "model": {
            "system": "structured_light",
            "method": "cs_3d",
            "temporal": "smooth",
            "attenuation": {"sigma_t": 0.3, "iterations": 3},
        },
        "recon": {"noise_sigma": sigma},
    }
    result = engine.reconstruct(spec, capture)
    assert result.array.shape == (3, 24, 10, 10)
    passes = result.report.model["attenuation"]["iterations"]
    assert passes[-1]["nrmse"] < passes[0]["nrmse"]
    assert result.report.model["penalty_weight"] > 0
    assert "smooth" in result.report.model["temporal"]
    assert np.all(np.isfinite(result.array))


def test_rays_round_trip() -> None:
    v = np.random.default_rng(0).random((2, 5, 3, 4))
    np.testing.assert_array_equal(to_volume(to_rays(v), v.shape), v)


@pytest.mark.parametrize("method", ["ls", "nnls", "cs_both", "cs_3d"])
def test_an_all_zero_capture_gives_zero_and_a_finite_residual(method: str) -> None:
    arrays = {"measurements": np.zeros((8, 4, 4)), "patterns": np.ones((8, 16))}
    result = engine.reconstruct({"model": {"system": "structured_light", "method": method}}, arrays)
    assert result.report.residual == 0.0
    assert not result.array.any()


@pytest.mark.parametrize("precision", PRECISIONS)
def test_per_row_codes_match_the_rows_solved_alone(precision: str) -> None:
    # per-row patterns batch one code per row: without coupling each row must come out as a
    # stripe capture of that row alone under that row's code; least squares exactly (its
    # minimum-norm solution is unique), cs_gradient at the same optimum of its objective (its
    # minimisers need not be unique), consistent with the data
    runtime.configure()
    rng = np.random.default_rng(3)
    depth, h, w, m = 16, 3, 4, 6
    truth = smoke_volume(depth, h, w, rng, puffs=4, radius=(0.2, 0.4))[0]
    codes = np.stack([stripe_patterns(m, depth, rng) for _ in range(h)], axis=-1)
    meas = np.einsum("kdh,dhw->khw", codes, truth)

    def run(method: str, measurements, patterns):
        spec = {"model": {"system": "structured_light", "method": method}}
        spec["recon"] = {"precision": precision, "tol": 1e-7, "max_iter": 5000}
        arrays = {"measurements": measurements, "patterns": patterns}
        return engine.reconstruct(spec, arrays).array.astype(np.float64)

    scale = float(truth.max())
    whole_ls, whole_tv = run("ls", meas, codes), run("cs_gradient", meas, codes)
    images = np.einsum("kdh,dhw->khw", codes, whole_tv)
    np.testing.assert_allclose(images, meas, rtol=0, atol=1e-3 * float(meas.max()))
    for row in range(h):
        alone = {"measurements": meas[:, row : row + 1], "patterns": codes[:, :, row]}
        ls = run("ls", **alone)
        np.testing.assert_allclose(whole_ls[:, row : row + 1], ls, rtol=0, atol=1e-5 * scale)
        tv = run("cs_gradient", **alone)
        ours = np.abs(np.diff(whole_tv[:, row], axis=0)).sum()
        theirs = np.abs(np.diff(tv[:, 0], axis=0)).sum()
        assert ours == pytest.approx(theirs, rel=2e-3)


def test_per_row_codes_take_attenuation_and_auto() -> None:
    from scenes import simulate_structured_light

    # measured: NRMSE per pass 0.435, 0.396, 0.392, 0.392 (auto took cs_both); 0.442 from the
    # same medium and codes without attenuation
    def member(sigma_t: float) -> dict:
        return simulate_structured_light(
            depth=24, height=12, width=12, patterns=8, sigma_t=sigma_t, seed=4, codes="rows"
        )

    capture, clear = member(0.3), member(0.0)
    assert capture["patterns"].shape == (8, 24, 12)
    spec = {
        "model": {
            "system": "structured_light",
            "method": "auto",
            "attenuation": {"sigma_t": 0.3, "iterations": 3},
        }
    }
    result = engine.reconstruct(spec, capture)
    model = result.report.model
    assert model["method"] in ("cs_gradient", "cs_both", "cs_3d")
    passes = model["attenuation"]["iterations"]
    unattenuated = engine.reconstruct({"model": {"system": "structured_light"}}, clear)
    assert passes[-1]["nrmse"] < 0.95 * passes[0]["nrmse"]
    assert passes[-1]["nrmse"] < 1.1 * unattenuated.report.metrics.nrmse
    assert np.all(np.isfinite(result.array)) and result.array.min() >= 0


def test_a_spent_time_budget_skips_the_per_row_share_search() -> None:
    from scenes import simulate_structured_light

    capture = simulate_structured_light(depth=24, height=12, width=12, patterns=8, codes="rows")
    spec = {"model": {"system": "structured_light", "method": "cs_3d"}}
    whole = engine.reconstruct(spec, capture).report.model
    assert set(whole["across_share_scores"]) == {"1", "2", "4"}
    # a budget spent by the per-ray start leaves no time for the search: the fixed share
    spec["recon"] = {"time_budget_s": 0.001}
    cut = engine.reconstruct(spec, capture)
    model = cut.report.model
    assert model["across_share_scores"] == {}
    assert model["across_share"] == 4.0
    assert "recon.time_budget_s spent before the search" in model["across_share_reason"]
    assert np.all(np.isfinite(cut.array))
