"""coded_strobing: known and searched periods, harmonic selection, the sub-harmonic guard."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from api_schemas import InputProblem
from scenes import simulate_coded_strobing

PERIOD = 1 / 97.3  # 25 fps camera, 2 kHz slots (L = 80), 50% open code, 1% noise


def _spec(precision: str = "float32", **model) -> dict:
    return {
        "model": {
            "system": "coded_strobing",
            "slots_per_frame": 80,
            "slot_seconds": 1 / 2000,
            **model,
        },
        "recon": {"data_scale": 255.0, "precision": precision},
    }


def _snr(x: np.ndarray, truth: np.ndarray) -> float:
    return float(20 * np.log10(np.linalg.norm(truth) / np.linalg.norm(x - truth)))


@pytest.fixture(scope="module")
def capture() -> dict[str, np.ndarray]:
    capture = simulate_coded_strobing(frames=50, period_seconds=PERIOD, harmonics=4, seed=0)
    capture.pop("noise_sigma")
    return capture


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_known_period_recovers_the_slot_series(capture, precision: str) -> None:
    result = engine.reconstruct(_spec(precision, period_seconds=PERIOD), capture)
    assert result.array.shape == (4000, 16, 16)
    assert result.array.dtype == np.dtype(precision)
    assert _snr(result.array, capture["ground_truth"]) > 25.0  # measured 29.4 dB (bar: 20)
    model = result.report.model
    assert model["harmonics_kept"] == [0, 1, 2, 3, 4]  # the scene has 4; 10 fit under Nyquist
    assert model["harmonics_modelled"] == 10
    assert model["period_source"] == "given"
    period = result.extras["one_period"]
    assert period.shape == (21, 16, 16)  # round(PERIOD / 0.5 ms) slots
    np.testing.assert_allclose(period, result.array[:21], rtol=0, atol=1e-3 * 255)


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_unknown_period_is_found(capture, precision: str) -> None:
    result = engine.reconstruct(_spec(precision, period_range_seconds=[1 / 150, 1 / 60]), capture)
    model = result.report.model
    error = abs(model["period_seconds"] - PERIOD) / PERIOD
    assert error < 0.0005  # measured 8e-6 (bar: 0.5%)
    assert model["period_source"] == "searched"
    assert _snr(result.array, capture["ground_truth"]) > 25.0  # measured 29.4 dB
    assert len(model["search"]["score_curve"]) == 256


def test_the_sub_harmonic_guard_picks_the_true_fundamental() -> None:
    # two harmonics: half the fundamental, with its 6 modelled harmonics, holds both of them
    # and so fits at least as well; the range holds both candidates
    capture = simulate_coded_strobing(frames=50, period_seconds=PERIOD, harmonics=2, seed=0)
    capture.pop("noise_sigma")
    result = engine.reconstruct(_spec(period_range_seconds=[1 / 150, 1 / 40]), capture)
    search = result.report.model["search"]
    dips = {round(p, 4): s for p, s in search["refined_dips"]}
    assert dips[round(2 * PERIOD, 4)] <= dips[round(PERIOD, 4)]  # measured 7.37e-5 vs 7.41e-5
    period = result.report.model["period_seconds"]
    assert abs(period - PERIOD) / PERIOD < 0.0005
    assert "the lowest residual was at period 0.02055" in search["choice_reason"]


def test_coded_beats_classical_strobing_at_equal_noise() -> None:
    kwargs = dict(frames=50, period_seconds=PERIOD, harmonics=4, seed=1, noise_sigma=20.0)
    snrs = {}
    for code in ("random", "strobe"):
        capture = simulate_coded_strobing(code=code, **kwargs)
        capture.pop("noise_sigma")
        result = engine.reconstruct(_spec(period_seconds=PERIOD, max_harmonic=4), capture)
        snrs[code] = _snr(result.array, capture["ground_truth"])
    assert snrs["random"] > snrs["strobe"] + 10.0  # measured 36.5 against 21.1 dB


def test_noise_free_capture_keeps_exactly_the_scene_harmonics() -> None:
    capture = simulate_coded_strobing(frames=40, harmonics=2, noise_sigma=0.0, seed=2)
    capture.pop("noise_sigma")
    result = engine.reconstruct(_spec("float64", period_seconds=PERIOD), capture)
    assert result.report.model["harmonics_kept"] == [0, 1, 2]
    assert _snr(result.array, capture["ground_truth"]) > 60.0


@pytest.mark.parametrize(
    ("model", "inputs", "phrase"),
    [
        ({"period_seconds": PERIOD}, {"code": np.ones(3999)}, r"code must be \(N,\) with N = M\*L"),
        ({"period_seconds": PERIOD}, {"code": np.full(4000, 0.5)}, "code must be binary"),
        ({"period_seconds": PERIOD}, {"code": np.zeros(4000)}, "shutter never opens"),
        ({"period_seconds": 1.5}, {}, "more than half the capture"),
        ({"period_range_seconds": [0.02, 0.01]}, {}, r"is empty: it needs 0 < min < max"),
        ({"period_range_seconds": [0.0005, 0.01]}, {}, "shortest period the slots can resolve"),
        ({}, {}, "give period_seconds, or period_range_seconds"),
    ],
)
def test_bad_input_is_refused_with_a_sentence(model, inputs, phrase) -> None:
    arrays = {"measurements": np.ones((50, 4, 4)), "code": np.ones(4000), **inputs}
    with pytest.raises(InputProblem, match=phrase):
        engine.reconstruct(_spec(**model), arrays)


def test_a_single_photodiode_series() -> None:
    capture = simulate_coded_strobing(frames=50, height=1, width=1, harmonics=3, seed=3)
    capture.pop("noise_sigma")
    single = {
        "measurements": capture["measurements"][:, 0, 0],
        "code": capture["code"],
        "ground_truth": capture["ground_truth"][:, 0, 0],
    }
    result = engine.reconstruct(_spec(period_seconds=PERIOD), single)
    assert result.array.shape == (4000,)
    assert result.extras["one_period"].shape == (21,)
    # one pixel: the keep rule's threshold is 6x the noise energy, so no noise harmonic passes
    assert set(result.report.model["harmonics_kept"]) <= {0, 1, 2, 3}
    assert _snr(result.array, single["ground_truth"]) > 20.0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_float32_is_computed_in_float32_and_agrees_with_float64(seed: int, monkeypatch) -> None:
    """recon.precision is honoured: the fit runs in the dtype asked for (the phases and the
    period search stay float64, see engine.periodic), and float32 loses nothing measurable."""
    from engine import periodic

    solved = []
    lstsq = periodic.np.linalg.lstsq

    def recording(a, b, *args, **kwargs):
        solved.append(a.dtype)
        return lstsq(a, b, *args, **kwargs)

    monkeypatch.setattr(periodic.np.linalg, "lstsq", recording)
    capture = simulate_coded_strobing(frames=50, period_seconds=PERIOD, harmonics=4, seed=seed)
    capture.pop("noise_sigma")
    truth = capture["ground_truth"]
    errors = {}
    for precision in ("float32", "float64"):
        solved.clear()
        result = engine.reconstruct(_spec(precision, period_seconds=PERIOD), capture)
        assert solved and set(solved) == {np.dtype(precision)}
        assert result.array.dtype == np.dtype(precision)
        assert result.report.model["harmonics_kept"] == [0, 1, 2, 3, 4]
        errors[precision] = np.linalg.norm(result.array - truth) / np.linalg.norm(truth)
    assert abs(errors["float32"] - errors["float64"]) < 1e-4, errors
