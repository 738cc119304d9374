"""flexible_voxels' panning candidate (engine.systems.flexible_voxels_panning): a capture of a
scene panning at one velocity is read as one moving image, its velocity found; a crossing
object and a still scene keep the refined merge. Members of no sample the candidate's
constants were picked on (zoo seeds 100, 11, 23 and the translate-only sample of seed 5)."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from api_schemas import parse_spec
from engine.systems.flexible_voxels_panning import MIN_TRAVEL_PX, still_refusal
from scenes import zoo
from scenes.zoo_captures import case, psnr


def _run(member: zoo.Member, **recon):
    c = case("flexible_voxels", member)
    result = engine.reconstruct(parse_spec({"model": c.model, "recon": recon}), c.arrays)
    return c, result


def _gain(c, result) -> float:
    return psnr(result.array, c.truth) - psnr(c.baseline, c.truth)


def test_a_panning_capture_is_read_as_one_moving_image() -> None:
    member = zoo.Member("shapes", "translate", 1.5, 180.0, 0.01, seed=34)
    c, result = _run(member)
    pan = result.report.model["panning"]
    assert pan["tried"] and pan["used"], pan["reason"]
    angle = np.deg2rad(member.direction_deg)
    truth = member.speed * np.array([np.sin(angle), np.cos(angle)])
    # measured: (0.02, -1.50) px a sub-frame against (0, -1.5)
    assert np.linalg.norm(np.asarray(pan["velocity_px"]) - truth) < 0.3, pan["velocity_px"]
    assert result.report.model["refinement"] == "panning_image"
    assert np.all(np.isfinite(result.array)) and result.array.shape == c.truth.shape
    # measured +8.47 dB over the better single interpretation (the merge alone: +0.09)
    assert _gain(c, result) >= 6.0


def test_a_smooth_pan_is_judged_by_the_smooth_fit_it_would_use() -> None:
    # the verdict fits the candidate with the penalty its final fit takes: judged by its TV fit
    # this pan kept the merge (z +1.06, +4.33 dB); by its smooth fit z -1.48, +7.38 dB
    c, result = _run(zoo.Member("smooth", "translate", 1.0, 300.0, 0.02, seed=35))
    pan = result.report.model["panning"]
    assert pan["used"] and pan["final_penalty"] == "smooth", pan["reason"]
    assert _gain(c, result) >= 6.0


def test_a_crossing_object_keeps_the_refined_merge() -> None:
    _, result = _run(zoo.Member("shapes", "object", 1.0, 45.0, 0.01, seed=32))
    pan = result.report.model["panning"]
    assert pan["tried"] and not pan["used"], pan["reason"]
    assert result.report.model["refinement"] == "gap_nonlocal_lowrank"


def test_a_still_capture_is_searched_and_read_at_full_resolution() -> None:
    c, result = _run(zoo.Member("natural", "static", 0.0, 0.0, 0.01, seed=33))
    pan = result.report.model["panning"]
    assert pan["tried"] and not pan["used"]
    assert pan["travel_px"] < MIN_TRAVEL_PX and "a still scene" in pan["reason"], pan["reason"]
    still = np.repeat(c.arrays["measurements"], 16, axis=0)
    assert psnr(result.array, c.truth) >= psnr(still, c.truth) - 0.05


def test_quality_fast_is_the_merge_without_the_panning_image() -> None:
    _, result = _run(zoo.Member("shapes", "translate", 1.5, 180.0, 0.01, seed=34), quality="fast")
    pan = result.report.model["panning"]
    assert not pan["tried"] and not pan["used"]
    assert "recon.quality fast" in pan["reason"]
    assert result.report.model["refinement"] is None


@pytest.mark.parametrize("travel, used", [(MIN_TRAVEL_PX * 0.75, False), (MIN_TRAVEL_PX * 2, True)])
def test_a_panning_image_that_hardly_moves_is_a_still_scene(travel: float, used: bool) -> None:
    pan = {"used": True, "tried": True, "travel_px": travel, "reason": "it predicts better"}
    verdict = still_refusal(pan)
    assert verdict["used"] is used
    assert ("a still scene" in verdict["reason"]) is not used


def test_the_verdict_asks_its_margin_in_standard_errors() -> None:
    """A candidate that predicts the held-out pixels better, but by less than the margin, is
    refused; p2c2's verdict (no margin) keeps it."""
    import jax.numpy as jnp

    from engine.auto.holdout import held_out_split
    from engine.systems.flexible_voxels_panning import MARGIN_SE
    from engine.systems.p2c2_translation import translation_verdict

    rng = np.random.default_rng(1)
    y = jnp.asarray(rng.random((1, 32, 32)), jnp.float32)
    split = held_out_split(y)
    pipeline = y + jnp.asarray(rng.normal(0, 0.1, y.shape), jnp.float32)
    # misses of their own, a little smaller: the paired z lands between -MARGIN_SE and 0
    candidate = y + jnp.asarray(rng.normal(0, 0.095, y.shape), jnp.float32)
    pan = {"tried": True, "velocity_px": [0.0, 1.0], "flow_guess_px": [0.0, 0.9]}
    kept = translation_verdict({**pan, "prediction": candidate}, pipeline, "merge", y, split)
    refused = translation_verdict(
        {**pan, "prediction": candidate}, pipeline, "merge", y, split, MARGIN_SE
    )
    assert -MARGIN_SE < kept["z"] < 0, kept["z"]
    assert kept["used"] and not refused["used"], refused["reason"]
    assert f"{-MARGIN_SE:+g} asked" in refused["reason"]


@pytest.mark.parametrize("guess, margin", [([0.05, 1.95], 0.0), ([0.3, 1.6], 1.0)])
def test_a_velocity_its_flow_agrees_with_asks_no_margin(guess, margin) -> None:
    from engine.systems.flexible_voxels_panning import AGREE_PX, MARGIN_SE, verdict_margin

    pan = {"velocity_px": [0.0, 2.0], "flow_guess_px": guess}
    asked, reason = verdict_margin(pan)
    assert asked == margin * MARGIN_SE
    assert (f"up to {AGREE_PX:g}" in reason) is (margin == 0.0), reason


def test_a_pan_that_agrees_with_its_flow_wins_at_under_one_standard_error() -> None:
    # zoo seed 44 (a sample the agreement was checked on, not picked on): kept the merge at
    # z -0.87 (+3.17 dB) with the margin asked; found within 0.08 px of its flow, +13.74
    member = zoo.sample(18, seed=44)[9]
    c, result = _run(member)
    pan = result.report.model["panning"]
    assert pan["used"] and pan["margin_se"] == 0.0, (pan["reason"], pan["margin_reason"])
    assert _gain(c, result) >= 10.0
