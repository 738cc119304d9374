"""p2c2: GAP with 3-D TV from the upsampled coarse level, then flow-constrained GAP; shapes
checked against the mask and s. The naive reading is the coarse level (measurement / binned
code sum) bilinearly upsampled; tests/engine/test_zoo.py checks the zoo."""

import numpy as np
import pytest

import engine
from api_schemas import InputProblem
from engine.systems.p2c2 import upsampled_level
from scenes import simulate_p2c2
from tests.marks import PRECISIONS_FLOAT64_SLOW


def _spec(flow_iterations: int) -> dict:
    return {
        "model": {"system": "p2c2", "spatial_factor": 2, "flow_iterations": flow_iterations},
        "recon": {"data_scale": 255.0},
    }


@pytest.fixture(scope="module")
def capture():
    return simulate_p2c2(height=64, width=64, factor=2, seed=0)


@pytest.fixture(scope="module")
def run(capture):
    return capture, engine.reconstruct(_spec(1), capture)


def _upsampled_psnr(capture) -> float:
    code = capture["mask"].reshape(8, 32, 2, 32, 2).sum((0, 2, 4))
    level = capture["measurements"] / np.maximum(code, 1)
    naive = upsampled_level(level, 2, 8).reshape(8, 64, 64)
    truth = capture["ground_truth"]
    return 10 * np.log10(truth.max() ** 2 / np.mean((naive - truth) ** 2))


def test_recovers_the_full_resolution_video(run) -> None:
    capture, result = run
    assert result.array.shape == (8, 64, 64)
    assert np.all(np.isfinite(result.array))
    # measured 21.40 dB against 20.31 for the upsampled coarse frames (seeds 1, 2: +1.08, +1.12)
    assert result.report.metrics.psnr > _upsampled_psnr(capture) + 0.8
    assert result.report.residual < 0.01


def test_the_flow_round_does_not_lose_to_the_first_pass(run, capture) -> None:
    _, with_flow = run
    first_pass = engine.reconstruct(_spec(0), capture)
    # measured +0.09 dB for one round on this scene (21.31 -> 21.40); since the first pass
    # became 3-D TV from the upsampled level (+1.1 dB over upsampling where per-frame TV from
    # A^T y was 6 dB below it on the textured scene), the flow rounds add only 0.1-0.2 dB
    assert with_flow.report.metrics.psnr > first_pass.report.metrics.psnr - 0.05


@pytest.mark.parametrize("precision", PRECISIONS_FLOAT64_SLOW)
def test_beats_upsampling_on_a_textured_scene(precision) -> None:
    """T = 8, s = 2, a textured disc over a textured background, two flow rounds."""
    capture = simulate_p2c2(height=64, width=64, factor=2, seed=0, textured=True)
    spec = _spec(2)
    spec["recon"]["precision"] = precision
    result = engine.reconstruct(spec, capture)
    assert result.array.dtype == np.dtype(precision)
    assert len(result.report.model["flow_rounds"]) == 2
    # measured 29.81 against 28.34 dB (seeds 1, 2: +1.76, +1.68)
    assert result.report.metrics.psnr > _upsampled_psnr(capture) + 1.2
    assert result.report.residual < 0.01


def test_the_flow_rounds_are_reported(run) -> None:
    _, result = run
    rounds = result.report.model["flow_rounds"]
    assert len(rounds) == 1
    assert 0.5 < rounds[0]["trusted_flow_fraction"] < 1.0  # occluded pixels fail the check


@pytest.mark.parametrize(
    ("meas_shape", "phrase"),
    [
        ((1, 32, 32), r"measurements must be \(K, 16, 16\)"),
        ((1, 15, 16), r"measurements must be \(K, 16, 16\)"),
    ],
)
def test_measurements_must_match_the_mask_divided_by_s(meas_shape, phrase) -> None:
    inputs = {
        "measurements": np.zeros(meas_shape, np.float32),
        "mask": np.ones((8, 32, 32), np.float32),
    }
    with pytest.raises(InputProblem, match=phrase):
        engine.reconstruct({"model": {"system": "p2c2", "spatial_factor": 2}}, inputs)


def test_mask_not_divisible_by_s_is_refused() -> None:
    inputs = {
        "measurements": np.zeros((1, 10, 10), np.float32),
        "mask": np.ones((8, 30, 31), np.float32),
    }
    with pytest.raises(InputProblem, match="not divisible by spatial_factor 3"):
        engine.reconstruct({"model": {"system": "p2c2", "spatial_factor": 3}}, inputs)
