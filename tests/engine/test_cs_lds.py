"""cs_lds: states by SVD, C by model-based CoSaMP; the issue's targets and bad input."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from api_schemas import InputProblem
from api_schemas.systems.cs_lds import generate_matrices
from scenes import simulate_cs_lds
from tests.marks import PRECISIONS_FLOAT64_SLOW, slow


def _snr(x: np.ndarray, truth: np.ndarray) -> float:
    return float(20 * np.log10(np.linalg.norm(truth) / np.linalg.norm(x - truth)))


def _spec(shape, generator=None, precision="float32", **model) -> dict:
    m = {"system": "cs_lds", "frame_shape": list(shape), **model}
    if generator is not None:
        m["matrices_generator"] = generator.model_dump()
    return {"model": m, "recon": {"data_scale": 255.0, "precision": precision}}


def test_fifty_times_compression_on_64x64_frames() -> None:
    capture = simulate_cs_lds(frames=60, height=64, width=64, compression=50.0, support=150)
    gen = capture.pop("generator")
    result = engine.reconstruct(_spec((64, 64), gen, basis="wavelet"), capture)
    assert result.array.shape == (60, 64, 64)
    # measured 24.35 dB (bar: 20 dB at 50x). auto picks Haar here by 1.5 % in the held-out
    # score and gets 21.9: at 50x a fifth of the rows held out is a noisy judge
    assert _snr(result.array, capture["ground_truth"]) > 23.0
    model = result.report.model
    assert model["state_dim"] == 11  # 10 dynamic modes + the mean frame
    assert "above the noise floor" in model["state_dim_reason"]
    assert model["compression"] == pytest.approx(4096 / 82)


@slow  # the default run's auto basis: the zoo's cs_lds members (tests/engine/test_zoo.py)
@pytest.mark.parametrize(
    ("kind", "basis"),
    [("wavelet", "db2 wavelet, 6 levels"), ("dct", "dct"), ("blocks", "haar wavelet, 6 levels")],
)
def test_auto_basis_at_twenty_times_for_three_kinds_of_texture(kind: str, basis: str) -> None:
    """C sparse in wavelets, in the DCT, or piecewise-constant blocks: auto picks the basis
    that predicts held-out innovation rows best; every kind at least 24 dB SNR at 20x (before
    the basis choice and the whitened states: 27.5, 17.1 and 21.6 dB; now 47.1, 44.5, 29.1)."""
    capture = simulate_cs_lds(kind=kind, compression=20.0, seed=0)
    gen = capture.pop("generator")
    result = engine.reconstruct(_spec((64, 64), gen), capture)
    model = result.report.model
    assert model["basis"] == basis
    assert set(model["basis_scores"]) == {"dct", "db2 wavelet, 6 levels", "haar wavelet, 6 levels"}
    assert "held-out innovation measurements" in model["basis_reason"]
    assert _snr(result.array, capture["ground_truth"]) > 24.0


@pytest.mark.parametrize("precision", PRECISIONS_FLOAT64_SLOW)
def test_uploaded_matrices_give_the_generated_result(precision: str) -> None:
    capture = simulate_cs_lds(frames=40, height=32, width=32, compression=10.0, support=60)
    gen = capture.pop("generator")
    from_generator = engine.reconstruct(_spec((32, 32), gen, precision), capture)
    phi_c, phi_i = generate_matrices(gen, 40, capture["measurements"].shape[1], (32, 32))
    uploaded = engine.reconstruct(
        _spec((32, 32), None, precision),
        {**capture, "phi_common": phi_c.astype(np.float32), "phi_innovation": phi_i},
    )
    assert uploaded.array.dtype == np.dtype(precision)
    np.testing.assert_allclose(uploaded.array, from_generator.array, atol=1e-3 * 255)
    assert _snr(uploaded.array, capture["ground_truth"]) > 20.0  # measured 22.8 dB (T = 40, 10x)


def test_a_given_state_dim_is_used() -> None:
    capture = simulate_cs_lds(frames=40, height=32, width=32, compression=10.0, support=60)
    gen = capture.pop("generator")
    result = engine.reconstruct(_spec((32, 32), gen, state_dim=11), capture)
    assert result.report.model["state_dim"] == 11
    assert result.report.model["state_dim_reason"] == "given"


def test_state_dimensions_of_one_bucket_share_a_compiled_cosamp() -> None:
    """The states are padded to a multiple of STATE_BUCKET and the support size is traced, so
    a capture whose state dimension (and so support) differs by a little compiles nothing new;
    the padding leaves the result as it was (the rows it adds are never measured)."""
    from engine.systems import cs_lds

    capture = simulate_cs_lds(frames=40, height=32, width=32, compression=10.0, support=60)
    gen = capture.pop("generator")
    first = engine.reconstruct(_spec((32, 32), gen, state_dim=9, basis="dct"), capture)
    compiled = [f._cache_size() for f in (cs_lds._cosamp_iteration, cs_lds._frames)]
    second = engine.reconstruct(_spec((32, 32), gen, state_dim=11, basis="dct"), capture)
    assert [f._cache_size() for f in (cs_lds._cosamp_iteration, cs_lds._frames)] == compiled
    assert first.report.model["support_rows"] != second.report.model["support_rows"]
    # unpadded (a bucket of one), the same fit to round-off
    cs_lds.STATE_BUCKET, bucket = 1, cs_lds.STATE_BUCKET
    try:
        unpadded = engine.reconstruct(_spec((32, 32), gen, state_dim=11, basis="dct"), capture)
    finally:
        cs_lds.STATE_BUCKET = bucket
    np.testing.assert_allclose(unpadded.array, second.array, atol=1e-3 * 255)


@pytest.mark.parametrize(
    ("model", "extra", "phrase"),
    [
        ({"state_dim": 40}, {}, "state_dim 40 is larger than the 30 common measurements"),
        ({}, {"phi_common": np.ones((30, 64))}, "give one or the other"),
        (
            {"matrices_generator": None},
            {"phi_common": np.ones((30, 64))},
            "phi_innovation is missing",
        ),
        (
            {"matrices_generator": None},
            {"phi_common": np.ones((30, 63)), "phi_innovation": np.ones((5, 10, 64))},
            r"phi_common must be \(Mc, N\) with N = 64",
        ),
        (
            {"matrices_generator": None},
            {"phi_common": np.ones((30, 64)), "phi_innovation": np.ones((5, 11, 64))},
            "together 41, but each frame has M = 40",
        ),
        ({"matrices_generator": {"seed": 1, "common": 40}}, {}, "innovation part needs at least"),
    ],
)
def test_bad_input_is_refused_with_a_sentence(model, extra, phrase) -> None:
    spec_model = {
        "system": "cs_lds",
        "frame_shape": [8, 8],
        "matrices_generator": {"seed": 1, "common": 30},
        **model,
    }
    if spec_model["matrices_generator"] is None:
        del spec_model["matrices_generator"]
    arrays = {"measurements": np.ones((5, 40)), **extra}
    with pytest.raises(InputProblem, match=phrase):
        engine.reconstruct({"model": spec_model}, arrays)
