"""p2c2's panning candidate (engine.systems.p2c2_translation): a capture of a scene panning at
one velocity is read as one moving image, its velocity found; a still scene keeps the flow
pipeline. Members of no sample the candidate's constants were picked on (zoo seed 100)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import engine
from api_schemas import parse_spec
from scenes import zoo
from scenes.zoo_captures import case, psnr


def _run(member: zoo.Member, **recon):
    c = case("p2c2", member)
    result = engine.reconstruct(parse_spec({"model": c.model, "recon": recon}), c.arrays)
    return c, result


def test_a_panning_scene_is_read_as_one_moving_image() -> None:
    member = zoo.Member("smooth", "translate", 2.0, 300.0, 0.01, seed=9)
    c, result = _run(member)
    pan = result.report.model["global_translation"]
    assert pan["tried"] and pan["used"] and pan["z"] < 0, pan["reason"]
    angle = np.deg2rad(member.direction_deg)
    truth = member.speed * np.array([np.sin(angle), np.cos(angle)])
    # measured: (-1.59, 0.88) px a sub-frame against (-1.73, 1.00)
    assert np.linalg.norm(np.asarray(pan["velocity_px"]) - truth) < 0.3, pan["velocity_px"]
    assert result.report.model["flow_rounds"] == []
    assert np.all(np.isfinite(result.array)) and result.array.shape == c.truth.shape
    # measured +9.30 dB over the upsampled coarse level (the flow pipeline alone: +1 to +5 on
    # such members of zoo seed 100)
    assert psnr(result.array, c.truth) - psnr(c.baseline, c.truth) >= 6.0


def test_a_still_scene_keeps_the_flow_pipeline() -> None:
    _, result = _run(zoo.Member("shapes", "static", 0.0, 0.0, 0.01, seed=12))
    pan = result.report.model["global_translation"]
    assert not pan["used"] and not pan["tried"], pan["reason"]
    assert pan["reason"].startswith("not tried: the first pass's median flow")
    assert len(result.report.model["flow_rounds"]) >= 1  # the pipeline ran its flow rounds


def test_a_given_iteration_count_skips_the_hold_out_and_the_candidate() -> None:
    _, result = _run(zoo.Member("smooth", "translate", 2.0, 300.0, 0.01, seed=9), max_iter=5)
    assert "global_translation" not in result.report.model


def test_a_given_weight_is_the_pipelines_and_the_candidate_says_it_was_not_tried() -> None:
    _, result = _run(zoo.Member("smooth", "translate", 2.0, 300.0, 0.01, seed=9), weight=0.3)
    pan = result.report.model["global_translation"]
    assert not pan["used"] and pan["reason"].startswith("not tried: recon.weight")
    assert result.report.model["weight"] == 0.3 and result.report.model["flow_rounds"]


def _truth_velocity(member: zoo.Member) -> np.ndarray:
    angle = np.deg2rad(member.direction_deg)
    return member.speed * np.array([np.sin(angle), np.cos(angle)])


@pytest.mark.parametrize(
    "member",
    [
        zoo.Member("natural", "translate", 2.0, 0.0, 0.01, seed=881787299),
        zoo.Member("shapes", "translate", 1.0, 135.0, 0.01, seed=306876895),
        zoo.Member("smooth", "translate", 1.5, 250.0, 0.0, seed=4),
    ],
    ids=lambda m: m.label(),
)
def test_the_search_finds_a_pan_from_a_first_pass_that_misreads_it(member) -> None:
    """The first pass reads a pan's direction to within ~16 degrees but its speed at 1/2 to
    1/28 (zoo samples 5 and 7): from a guess 15 degrees off at a tenth of the speed, the
    search still lands within 0.4 px a sub-frame of the truth."""
    from engine.auto.holdout import held_out_split
    from engine.operators.p2c2 import P2C2
    from engine.solvers.driver import Trace
    from engine.systems import p2c2 as system
    from engine.systems import p2c2_translation as translation

    c = case("p2c2", member)
    spec = parse_spec({"model": c.model, "recon": {}})
    capture = system.read_capture(spec, c.arrays, np.dtype(np.float32))
    op = P2C2(jnp.asarray(capture.mask), snapshots=1, factor=c.model["spatial_factor"])
    truth = _truth_velocity(member)
    angle = np.deg2rad(15.0)
    turn = np.array([[np.cos(angle), np.sin(angle)], [-np.sin(angle), np.cos(angle)]])
    guess = turn @ truth / 10
    velocity, _, prediction, curve, _ = translation.search_velocity(
        lambda v, keep: system.translation_operator(capture, op, v, keep),
        capture.y,
        held_out_split(capture.y, capture.data_terms).held,
        translation.TRANSLATION_WEIGHT,
        float(np.mean(capture.level)) / capture.scale,
        guess,
        Trace("test"),
    )
    assert np.linalg.norm(velocity - truth) < 0.4, (velocity, truth, curve)
    assert np.all(np.isfinite(np.asarray(prediction)))


def test_a_velocity_against_the_first_pass_flow_is_refused_even_where_it_predicts_better() -> None:
    """On a noisy capture the search can follow the noise: a velocity that points against the
    first pass's flow is refused (zoo seed 11's slow noisy pan, searched at a lower gate:
    -2.3 dB), and with within_deg (p2c2's FLOW_AGREE_DEG) one that points that far off it."""
    from engine.auto.holdout import held_out_split
    from engine.systems.p2c2_translation import translation_verdict

    rng = np.random.default_rng(0)
    y = jnp.asarray(rng.random((1, 16, 16)), jnp.float32)
    split = held_out_split(y)
    nearer = y + 0.01  # predicts the held-out measurements better than the pipeline's 0.1 off
    # [0.1, 0.4] is 32 degrees off the flow, [0.05, 0.4] 25
    cases = [([-0.15, -0.27], 90, False), ([0.1, 0.4], 90, True), ([0.1, 0.4], 30, False)]
    for velocity, within, used in [*cases, ([0.05, 0.4], 30, True)]:
        pan = {
            "tried": True,
            "prediction": nearer,
            "velocity_px": velocity,
            "flow_guess_px": [-0.017, 0.052],
            "weight": 0.01,
        }
        verdict = translation_verdict(pan, y + 0.1, "40", y, split, within_deg=within)
        assert verdict["z"] < 0 and verdict["used"] is used, verdict["reason"]
        assert ("degrees off the first pass's flow" in verdict["reason"]) is not used


def test_a_smooth_pan_is_fitted_with_the_smooth_penalty_where_it_predicts_better() -> None:
    """The panning image's final fit takes TV or the quadratic smoothness penalty, whichever
    predicts the held-out measurements better (the verdict itself stays TV's). Measured on
    smooth pans seeds 35-37 (no zoo sample the factors were read on): p2c2 +6.0 to +6.3 dB over
    the TV fit where the pan won; this member 27.67 -> 33.69 dB."""
    from unittest import mock

    from engine.systems import p2c2_translation as translation

    c = case("p2c2", zoo.Member("smooth", "translate", 2.0, 200.0, 0.02, seed=36))
    spec = parse_spec({"model": c.model, "recon": {}})
    result = engine.reconstruct(spec, c.arrays)
    pan = result.report.model["global_translation"]
    assert pan["used"] and pan["final_penalty"] == "smooth", pan["reason"]
    assert result.report.model["weight"] == pan["final_weight"]
    with mock.patch.object(translation, "SMOOTH_FACTORS", ()):
        tv_only = engine.reconstruct(spec, c.arrays)
    assert tv_only.report.model["global_translation"]["final_penalty"] == "tv"
    assert psnr(result.array, c.truth) >= psnr(tv_only.array, c.truth) + 3.0


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_the_smooth_penalty_is_the_gradient_energy_and_an_unknown_one_is_refused(dtype) -> None:
    import jax

    from engine import runtime
    from engine.priors import smoothness
    from engine.systems import p2c2_translation as translation

    runtime.configure()  # x64 on: the array's dtype is the precision
    x = jnp.asarray(np.random.default_rng(1).standard_normal((9, 11)), dtype)
    np.testing.assert_allclose(
        smoothness.gradient_energy_gradient(x),
        jax.grad(smoothness.gradient_energy)(x),
        rtol=1e-5,
        atol=1e-5,
    )
    with pytest.raises(ValueError, match="unknown penalty 'l1'"):
        translation.fit(None, x, 0.1, 0.0, 5, "l1")


def test_a_slow_noisy_pan_is_not_judged_on_the_tenth_its_velocity_was_picked_on() -> None:
    """The velocity is searched on a held-out tenth of its own, so the verdict's tenth judges a
    velocity not picked on it: zoo seed 400's slow noisy pan, searched and judged on one tenth,
    won its verdict at a wrong velocity and lost 4.0 dB to upsampling; measured +2.22 dB."""
    member = zoo.Member("shapes", "translate", 0.4, 30.0, 0.02, seed=590202438)
    c, result = _run(member)
    assert np.all(np.isfinite(result.array))
    assert psnr(result.array, c.truth) - psnr(c.baseline, c.truth) >= 1.0
