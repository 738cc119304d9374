"""multi_exposure's refinement with the non-local prior (engine.systems.multi_exposure_refine):
on zoo members it was not chosen on (seed 11), it is kept where leaving each frame out says it
predicts better and then beats the joint TV deconvolution (recon.quality fast) on a
photograph; on piecewise-constant shapes it is left out; 'best' is refused."""

from __future__ import annotations

import pytest

import engine
from api_schemas import parse_spec
from api_schemas.errors import InputProblem
from scenes import zoo
from scenes.zoo_captures import case, psnr

SAMPLE = zoo.sample(9, seed=11)


def _run(c, **recon):
    return engine.reconstruct(parse_spec({"model": c.model, "recon": recon}), c.arrays)


def test_a_photograph_is_refined_and_gains_over_tv_alone() -> None:
    c = case("multi_exposure", SAMPLE[6])  # natural/static, 1% noise
    refined, fast = _run(c), _run(c, quality="fast")
    report = refined.report.model["refinement"]
    assert report["used"] and report["z"] < -2.0, report
    assert "quality fast" in fast.report.model["refinement"]["reason"]
    assert fast.report.model["weight"] == refined.report.model["weight"]
    # measured: +1.10 dB
    assert psnr(refined.array, c.truth) >= psnr(fast.array, c.truth) + 0.5


def test_shapes_keep_tv() -> None:
    c = case("multi_exposure", SAMPLE[1])  # shapes/translate, 2% noise
    result = _run(c)
    report = result.report.model["refinement"]
    assert result.report.model["regularizer"] == "tv"
    assert not report["used"] and report["z"] > -2.0, report
    assert psnr(result.array, c.truth) == pytest.approx(
        psnr(_run(c, quality="fast").array, c.truth), abs=1e-6
    )


def test_quality_best_is_refused_for_multi_exposure() -> None:
    c = case("multi_exposure", SAMPLE[1])
    with pytest.raises(InputProblem, match=r"recon\.quality for multi_exposure is 'fast'"):
        parse_spec({"model": c.model, "recon": {"quality": "best"}})
