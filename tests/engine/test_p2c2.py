"""p2c2: GAP-TV, then flow-constrained GAP; shapes checked against the mask and s."""

import numpy as np
import pytest

import engine
from api_schemas import InputProblem
from scenes import simulate_p2c2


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


def test_recovers_the_full_resolution_video(run) -> None:
    capture, result = run
    assert result.array.shape == (8, 64, 64)
    assert np.all(np.isfinite(result.array))
    truth = capture["ground_truth"]
    # what the coarse sensor shows without any model: each low-res pixel's mean, upsampled
    coarse = capture["measurements"] / np.maximum(
        capture["mask"].reshape(8, 32, 2, 32, 2).sum((0, 2, 4)), 1
    )
    naive = np.repeat(np.repeat(coarse, 2, axis=1), 2, axis=2).repeat(8, axis=0)
    naive_psnr = 10 * np.log10(truth.max() ** 2 / np.mean((naive - truth) ** 2))
    # measured 22.4+ dB against 20.1 for the upsampled coarse frames
    assert result.report.metrics.psnr > naive_psnr + 1.5
    assert result.report.residual < 0.01


def test_the_flow_round_does_not_lose_to_the_first_pass(run, capture) -> None:
    _, with_flow = run
    first_pass = engine.reconstruct(_spec(0), capture)
    # measured +0.37 dB for one round on this scene (22.35 -> 22.72; +0.44 to +0.56 dB after
    # 2-3 rounds over three seeds): the issue's +1 dB is not reached
    assert with_flow.report.metrics.psnr > first_pass.report.metrics.psnr + 0.25


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_flow_constraint_beats_sparsity_alone_by_a_decibel_on_a_textured_scene(precision) -> None:
    """The issue's target, T = 8, s = 2, on a scene flow can lock onto (a textured disc over a
    textured background); the flat-disc scene above gains only ~0.5 dB, its flow being mostly
    guessed (0.9 px mean error against 0.2 px on the true frames)."""
    capture = simulate_p2c2(height=64, width=64, factor=2, seed=0, textured=True)
    specs = [_spec(n) for n in (0, 2)]
    for spec in specs:
        spec["recon"]["precision"] = precision
    sparsity, constrained = (engine.reconstruct(spec, capture) for spec in specs)
    assert constrained.array.dtype == np.dtype(precision)
    assert len(constrained.report.model["flow_rounds"]) == 2
    # measured 22.01 -> 23.54 dB (seeds 1, 2: +1.90, +1.80; 3 rounds: +1.74 to +2.28)
    assert constrained.report.metrics.psnr > sparsity.report.metrics.psnr + 1.0
    assert constrained.report.residual < 0.01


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
