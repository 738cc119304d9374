"""p2c2's panning candidate (engine.systems.p2c2_translation): a capture of a scene panning at
one velocity is read as one moving image, its velocity found; a still scene keeps the flow
pipeline. Members of no sample the candidate's constants were picked on (zoo seed 100)."""

from __future__ import annotations

import numpy as np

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
