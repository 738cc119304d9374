"""An all-zero capture (a capped lens, a dead sensor) through every system: a finite, all-zero
or near-zero result and a finite residual, never a NaN from dividing by ||y|| = 0."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from api_schemas import parse_spec
from scenes import simulate_cs_lds, zoo
from scenes.zoo_captures import case

MEMBER = zoo.sample(1, seed=11)[0]
ZOO_SYSTEMS = (
    "coded_exposure",
    "p2c2",
    "flexible_voxels",
    "single_pixel",
    "multi_exposure",
    "structured_light",
    "coded_strobing",
)


def _capture(system: str) -> tuple[dict, dict]:
    if system == "cs_lds":
        capture = simulate_cs_lds(frames=30, height=16, width=16, seed=0)
        model = {
            "system": "cs_lds",
            "frame_shape": [16, 16],
            "matrices_generator": capture["generator"].model_dump(),
        }
        return model, {"measurements": capture["measurements"]}
    c = case(system, MEMBER)
    return c.model, dict(c.arrays)


@pytest.mark.parametrize("system", [*ZOO_SYSTEMS, "cs_lds"])
def test_an_all_zero_capture_gives_a_finite_near_zero_result(system: str) -> None:
    model, arrays = _capture(system)
    arrays["measurements"] = np.zeros_like(arrays["measurements"])
    result = engine.reconstruct(parse_spec({"model": model}), arrays)
    assert np.all(np.isfinite(result.array))
    assert float(np.max(np.abs(result.array))) < 1e-3
    assert np.isfinite(result.report.residual)
