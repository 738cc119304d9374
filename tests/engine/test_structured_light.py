"""structured_light: per-ray solvers against a linear program, the seed's 1-D ordering, the
attenuation correction, temporal coupling, noise, and bad input."""

from __future__ import annotations

import itertools

import jax.numpy as jnp
import numpy as np
import pytest

import engine
from api_schemas import InputProblem
from bench.reference_cs_lp import cs_both_lp
from engine import runtime
from engine.solvers import per_ray
from scenes import simulate_smoke_rays, simulate_structured_light
from scenes.structured_light import smoke_ray, stripe_patterns
from tests.marks import slow

PRECISIONS = ["float32", "float64"]


def _run(capture: dict, precision: str = "float32", recon: dict | None = None, **model):
    spec = {
        "model": {"system": "structured_light", **model},
        "recon": {"precision": precision, **(recon or {})},
    }
    return engine.reconstruct(spec, capture)


def _median_ray_nrmse(x: np.ndarray, truth: np.ndarray) -> float:
    x, truth = x.reshape(len(x), -1), truth.reshape(len(truth), -1)
    return float(np.median(np.linalg.norm(x - truth, axis=0) / np.linalg.norm(truth, axis=0)))


@pytest.mark.parametrize("precision", PRECISIONS)
def test_admm_reaches_the_linear_programs_optimum(precision: str) -> None:
    runtime.configure()
    dtype = runtime.real_dtype(precision)
    rng = np.random.default_rng(4)
    depth, m = 64, 12
    rho = np.stack([smoke_ray(depth, rng) for _ in range(3)])
    a = stripe_patterns(m, depth, rng)
    b = jnp.asarray((rho @ a.T)[None], dtype)
    xs = per_ray.make_x_step(a, np.eye(depth) + per_ray.depth_gram(depth), None, dtype, b)
    x, trace = per_ray.cs_admm(xs, b, per_ray.CsWeights(1.0, 1.0), 3000, None)
    x = np.asarray(x[0], np.float64)

    def objective(v):
        return v.sum(axis=-1) + np.abs(np.diff(v, axis=-1)).sum(axis=-1)

    lp = np.stack([cs_both_lp(a, np.asarray(b[0, i], np.float64)) for i in range(3)])
    assert np.all(x >= 0)
    np.testing.assert_allclose(x @ a.T, rho @ a.T, rtol=2e-3, atol=2e-3)
    # the optimum, not just a feasible point
    np.testing.assert_allclose(objective(x), objective(lp), rtol=2e-3)
    assert trace.iterations == 3000


@pytest.mark.parametrize("precision", PRECISIONS)
def test_attenuated_x_step_meets_its_constraint_ray_by_ray(precision: str) -> None:
    runtime.configure()
    dtype = runtime.real_dtype(precision)
    rng = np.random.default_rng(5)
    depth, m, rays = 16, 6, 5
    a = stripe_patterns(m, depth, rng)
    factors = rng.uniform(0.2, 1.0, size=(1, rays, depth))
    b = rng.uniform(size=(1, rays, m))
    r = rng.standard_normal((1, rays, depth))
    metric = np.eye(depth) + per_ray.depth_gram(depth)
    xs = per_ray.make_x_step(a, metric, factors, dtype)
    x = np.asarray(per_ray.x_step_apply(xs, jnp.asarray(r, dtype), jnp.asarray(b, dtype), 0.0))
    tol = 1e-4 if precision == "float32" else 1e-10
    for i in range(rays):  # the KKT conditions of min 1/2 x'Mx - r'x s.t. A_a x = b, per ray
        a_ray = a * factors[0, i]
        np.testing.assert_allclose(a_ray @ x[0, i], b[0, i], atol=tol)
        lam, *_ = np.linalg.lstsq(a_ray.T, r[0, i] - metric @ x[0, i], rcond=None)
        np.testing.assert_allclose(a_ray.T @ lam, r[0, i] - metric @ x[0, i], atol=tol * 10)


@pytest.mark.parametrize("precision", PRECISIONS)
def test_one_dimensional_rays_keep_the_seeds_ordering(precision: str) -> None:
    capture = simulate_smoke_rays(depth=128, patterns=32, rays=16)
    errors = {
        method: _median_ray_nrmse(
            _run(capture, precision, method=method).array, capture["ground_truth"]
        )
        for method in ("ls", "nnls", "cs_value", "cs_gradient", "cs_both")
    }
    # measured (float32): 0.849, 0.256, 0.128, 0.0006, 0.0006; the seed: 0.330, 0.177, 0.026,
    # 0.007, 0.001
    assert errors["ls"] > errors["nnls"] > errors["cs_value"] > errors["cs_gradient"]
    assert errors["cs_both"] <= 1.5 * errors["cs_gradient"] + 1e-3
    assert errors["cs_both"] <= 0.01  # the bar at m = D/4, noise-free


def test_auto_picks_a_gradient_prior_and_says_why() -> None:
    capture = simulate_smoke_rays(depth=128, patterns=32, rays=16)
    result = _run(capture, method="auto")
    model = result.report.model
    # measured held-out errors: ls 0.28, nnls 0.21, cs_value 0.17, cs_gradient 0.029, cs_both 0.027
    assert model["method"] in ("cs_both", "cs_gradient")
    assert set(model["method_scores"]) == {
        "ls",
        "nnls",
        "cs_value",
        "cs_gradient",
        "cs_both",
        "cs_3d",
    }
    assert model["method_scores"][model["method"]] < 0.5 * model["method_scores"]["nnls"]
    assert "held-out patterns" in model["method_reason"]


@pytest.mark.parametrize("precision", PRECISIONS)
def test_volume_shape_and_error(precision: str) -> None:
    capture = simulate_structured_light(depth=32, height=16, width=12, patterns=16, seed=1)
    result = _run(capture, precision, method="cs_both")
    assert result.array.shape == (32, 16, 12)
    assert result.array.min() >= 0
    # measured 0.125 (ls: 0.72)
    assert result.report.metrics.nrmse < 0.16
    assert _run(capture, precision, method="ls").report.metrics.nrmse > 0.5


@pytest.mark.parametrize("precision", PRECISIONS)
def test_attenuation_correction_lowers_the_error_every_iteration(precision: str) -> None:
    capture = simulate_structured_light(
        depth=32, height=16, width=16, patterns=16, sigma_t=0.3, seed=1
    )
    result = _run(
        capture, precision, method="cs_both", attenuation={"sigma_t": 0.3, "iterations": 6}
    )
    passes = result.report.model["attenuation"]["iterations"]
    errors = [p["nrmse"] for p in passes]
    # measured 0.318, 0.113, 0.043, 0.023, 0.018 (stops at a change below 1%)
    assert len(errors) >= 4
    assert all(later < earlier for earlier, later in itertools.pairwise(errors))
    assert errors[-1] < 0.1 * errors[0]
    assert result.report.model["attenuation"]["lowest_transmission"] < 0.5
    changes = [p["relative_change"] for p in passes[1:]]
    assert changes[0] > changes[-1]


@pytest.mark.parametrize(
    ("optical_depth", "seed", "noise"),
    [(0.5, 0, 0.0), pytest.param(2.0, 0, 0.0, marks=slow), (0.1, 2, 0.01)],
)
def test_sigma_is_estimated_from_patterns_projected_from_two_sides(
    optical_depth: float, seed: int, noise: float
) -> None:
    from engine.operators.structured_light import attenuation_factors

    runtime.configure()
    sides = ["left", "right"] * 8
    clear = simulate_structured_light(depth=32, height=16, width=16, patterns=16, seed=seed)
    unit = attenuation_factors(jnp.asarray(clear["ground_truth"]), 1.0, "left")
    sigma = optical_depth / float(jnp.max(-jnp.log(unit)))
    capture = simulate_structured_light(
        depth=32, height=16, width=16, patterns=16, seed=seed, sigma_t=sigma, projector_from=sides
    )
    recon = {}
    if noise:  # as bench.structured_light.sigma_rows adds it; the lab gives its level
        clean = capture["measurements"].astype(np.float64)
        level = noise * float(np.sqrt(np.mean(clean**2)))
        noisy = clean + np.random.default_rng(seed + 100).normal(0, level, clean.shape)
        capture, recon = (
            {**capture, "measurements": noisy.astype(np.float32)},
            {"noise_sigma": level},
        )

    def run(sigma_t):
        att = {"sigma_t": sigma_t, "iterations": 6, "projector_from": sides}
        return _run(capture, method="cs_both", attenuation=att, recon=recon)

    estimated, true = run(None), run(sigma)
    report = estimated.report.model["attenuation"]
    assert report["sigma_t_reason"].startswith("estimated: the most self-consistent")
    # measured: -0.2 % / -0.1 % off the true sigma_t noise-free (optical depth 0.5 / 2); seed 2
    # at 1 % noise, depth 0.1: +3.8 % (-60 % when only 4 lines of rays were scored, not 16);
    # within 10 % on all 48 captures of seeds 0-3 at 0, 1 and 3 % noise
    # (bench.structured_light.sigma_rows)
    assert report["sigma_t"] == pytest.approx(sigma, rel=0.02 if noise == 0 else 0.1)
    # measured NRMSE 1.0 x the true sigma_t's on all three. The NRMSE near an exact fit moves a
    # lot with sigma_t: on the bench it is within 10 % on most captures, up to 1.6x on a few
    assert estimated.report.metrics.nrmse <= 1.1 * true.report.metrics.nrmse


def test_temporal_smoothness_helps_a_slowly_drifting_medium() -> None:
    capture = simulate_structured_light(
        depth=32, height=16, width=16, patterns=8, frames=6, drift=0.25, seed=2
    )
    alone = _run(capture, method="cs_both", temporal="independent")
    coupled = _run(capture, method="cs_both", temporal="smooth")
    assert coupled.array.shape == (6, 32, 16, 16)
    assert "smooth" in coupled.report.model["temporal"]
    # measured 0.223 independent, 0.197 coupled
    assert coupled.report.metrics.nrmse < alone.report.metrics.nrmse - 0.01


def test_noise_sigma_turns_the_constraint_into_a_penalty() -> None:
    capture = simulate_structured_light(
        depth=32, height=16, width=16, patterns=16, noise=0.01, seed=3
    )
    sigma = 0.01 * float(np.abs(capture["measurements"]).max())
    exact = _run(capture, method="cs_both")
    penalised = _run(capture, method="cs_both", recon={"noise_sigma": sigma})
    assert penalised.report.model["penalty_weight"] > 0
    # measured 0.287 as a constraint, 0.10 with the noise-derived weight
    assert penalised.report.metrics.nrmse < 0.7 * exact.report.metrics.nrmse


@pytest.mark.parametrize(
    ("shapes", "model", "message"),
    [
        (
            {"measurements": (4, 8, 8), "patterns": (5, 16)},
            {},
            "patterns has 5 patterns (rows) but measurements has 4 images per time step",
        ),
        (
            {"measurements": (4, 8, 8), "patterns": (4, 1)},
            {},
            "patterns has D = 1 depth slice; a volume needs at least 2",
        ),
        (
            {"measurements": (8, 8), "patterns": (4, 16)},
            {},
            "measurements must be (m, H, W), one camera image per pattern, or (T, m, H, W)",
        ),
        (
            {"measurements": (4, 8, 8), "patterns": (4, 16)},
            {"attenuation": {"sigma_t": None}},
            "attenuation.sigma_t is null (estimate it) but there are only 4 patterns",
        ),
        (
            {"measurements": (8, 8, 8), "patterns": (8, 16)},
            {"attenuation": {"sigma_t": None, "projector_from": "top"}},
            "attenuation.sigma_t cannot be estimated from this capture: every pattern is "
            "projected from the top, and then a denser medium explains the images as well as the "
            "true one. Project some of the patterns from the opposite side (bottom)",
        ),
        (
            {"measurements": (8, 8, 8), "patterns": (8, 16)},
            {"attenuation": {"sigma_t": None, "projector_from": ["left", "top"] * 4}},
            "attenuation.sigma_t can be estimated only from patterns projected from two opposite "
            "sides (left and right, or top and bottom); these come from left, top",
        ),
        (
            {"measurements": (8, 8, 8), "patterns": (8, 16)},
            {"attenuation": {"sigma_t": 0.1, "projector_from": ["left", "right"]}},
            "attenuation.projector_from lists 2 sides but there are 8 patterns",
        ),
        (
            {"measurements": (4, 8, 6), "patterns": (4, 16, 6)},
            {},
            "patterns (m, D, H) has codes for 6 camera rows but the images have 8 rows",
        ),
        (
            {"measurements": (4, 8, 8), "patterns": (4, 16, 8, 8)},
            {},
            "patterns must be (m, D): the light each pattern puts on each of the D depth "
            "slices, or (m, D, H): one code per camera row",
        ),
        (
            {"measurements": (4, 8, 8), "patterns": (4, 16, 8)},
            {"attenuation": {"sigma_t": 0.1, "projector_from": "top"}},
            "per-row patterns (m, D, H) need the projector's light to run along the image rows",
        ),
    ],
)
def test_bad_shapes_are_refused_with_a_sentence(shapes, model, message) -> None:
    arrays = {role: np.ones(shape) for role, shape in shapes.items()}
    with pytest.raises(InputProblem, match=message.replace("(", r"\(").replace(")", r"\)")):
        _run(arrays, method="cs_both", **model)


def test_negative_patterns_are_refused() -> None:
    arrays = {"measurements": np.ones((4, 8, 8)), "patterns": -np.eye(4, 16)}
    with pytest.raises(InputProblem, match="a projector's light cannot be negative"):
        _run(arrays, method="ls")
