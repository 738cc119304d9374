"""coded_exposure through engine.reconstruct: recovery bounds, precision, scale, bad input."""

import numpy as np
import pytest

import engine
from api_schemas import InputProblem
from scenes import simulate_coded_exposure
from tests.marks import PRECISIONS_FLOAT64_SLOW

SPEC = {"model": {"system": "coded_exposure"}}


def _spec(**recon) -> dict:
    return {**SPEC, "recon": recon}


@pytest.fixture(scope="module")
def capture() -> dict[str, np.ndarray]:
    return simulate_coded_exposure(snapshots=2, frames_per_snapshot=8, height=48, width=48, seed=0)


@pytest.fixture(scope="module")
def reconstructed(capture):
    """engine.reconstruct(_spec(**recon), capture), each recon once per module: several tests
    assert different properties of the same reconstruction (quality mode: 10-20 s each)."""
    done = {}

    def get(**recon):
        key = tuple(sorted(recon.items()))
        if key not in done:
            done[key] = engine.reconstruct(_spec(**recon), capture)
        return done[key]

    return get


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_gap_tv_recovers_a_simulated_capture(reconstructed, precision: str) -> None:
    result = reconstructed(precision=precision, data_scale=255.0, prior="tv")
    assert result.array.shape == (16, 48, 48)
    assert result.array.dtype == np.dtype(precision)
    report = result.report
    # Measured 25.5 dB (both precisions) on this 48x48 scene; the back-projection gets 19.2.
    assert report.metrics is not None and report.metrics.psnr > 24.5
    assert report.metrics.ssim > 0.85
    assert report.residual < 0.01  # GAP ends near the measurement manifold
    assert report.solver.name == "gap_accelerated"
    assert report.solver.iterations == 40
    assert report.solver.stop_reason == "max_iter=40 reached"
    assert report.model["data_scale"] == 255.0


@pytest.mark.parametrize("precision", PRECISIONS_FLOAT64_SLOW)
def test_quality_mode_beats_gap_tv(reconstructed, precision: str) -> None:
    tv = reconstructed(precision=precision, data_scale=255.0, prior="tv")
    auto = reconstructed(precision=precision, data_scale=255.0)
    assert auto.array.dtype == np.dtype(precision)
    model = auto.report.model
    assert model["quality_mode"] is True
    assert model["prior"] == f"gap_{model['start']}+nonlocal_lowrank"
    assert "quality mode" in model["prior_reason"] and "no time budget" in model["prior_reason"]
    assert (
        model["nonlocal"]["rounds"] == 5 and not model["nonlocal"]["schedule_shortened_for_budget"]
    )
    assert auto.report.solver.iterations == 40 + 25
    assert auto.report.residual < 0.01
    # measured on this 48x48 scene: 26.37 against GAP-TV's 25.54 dB (both precisions); the
    # hold-out picks the 3-D TV start here, which ends 1.13 dB below the per-frame start
    # (27.50): the one capture of four from this simulator where it picks the worse one
    assert auto.report.metrics.psnr > tv.report.metrics.psnr + 0.5
    assert auto.report.metrics.ssim > tv.report.metrics.ssim


def test_auto_takes_the_fast_mode_when_the_budget_is_short(reconstructed) -> None:
    result = reconstructed(data_scale=255.0, time_budget_s=1e-3)
    model = result.report.model
    assert model["quality_mode"] is False and model["prior"] == "tv_per_frame_static"
    assert "fast mode" in model["prior_reason"] and "1e-03" not in model["prior_reason"]
    assert "nonlocal" not in model


def test_a_long_budget_runs_the_whole_best_schedule(reconstructed) -> None:
    from engine.systems.coded_exposure_quality import BEST

    result = reconstructed(data_scale=255.0, time_budget_s=1e4)
    model = result.report.model
    assert model["quality_mode"] is True and model["quality"] == "best"
    assert "within the 10000 s budget" in model["prior_reason"]
    assert model["nonlocal"]["rounds"] == BEST.rounds
    assert not model["nonlocal"]["schedule_shortened_for_budget"]


def test_a_longer_budget_never_gives_a_worse_result(capture, reconstructed) -> None:
    """quality auto along its time curve: fast, the best schedule cut to a third of its time,
    the whole of it."""
    full = reconstructed(data_scale=255.0, time_budget_s=1e4).report
    third = engine.reconstruct(
        _spec(data_scale=255.0, time_budget_s=full.timings_s["solve"] / 3), capture
    ).report
    fast = reconstructed(data_scale=255.0, time_budget_s=1e-3).report
    assert fast.model["quality"] == "fast"
    assert third.model["nonlocal"]["schedule_shortened_for_budget"]
    assert third.model["nonlocal"]["rounds"] < full.model["nonlocal"]["rounds"]
    psnrs = [r.metrics.psnr for r in (fast, third, full)]
    assert psnrs == sorted(psnrs), psnrs


@pytest.mark.parametrize("quality", ["fast", "balanced", "best"])
def test_each_quality_level_is_honoured(capture, quality: str) -> None:
    result = engine.reconstruct(_spec(data_scale=255.0, quality=quality), capture)
    model = result.report.model
    assert model["quality"] == quality
    assert model["quality_mode"] is (quality != "fast")
    assert model["prior_reason"].startswith(f"recon.quality {quality}")


def test_float32_and_float64_agree(reconstructed) -> None:
    a = reconstructed(precision="float32", data_scale=255.0).array
    b = reconstructed(precision="float64", data_scale=255.0).array
    assert np.max(np.abs(a - b)) < 1e-3 * 255


def test_baseline_is_beaten(capture, reconstructed) -> None:
    """The prior earns its keep: the result beats the back-projection y / sum(mask)."""
    mask, meas, truth = capture["mask"], capture["measurements"], capture["ground_truth"]
    naive = np.repeat(meas / np.maximum(mask.sum(0), 1), 8, axis=0)
    naive_psnr = 10 * np.log10(truth.max() ** 2 / np.mean((naive - truth) ** 2))
    psnr = reconstructed(precision="float32", data_scale=255.0).report.metrics.psnr
    assert psnr > naive_psnr + 5


@pytest.mark.parametrize("factor", [1e-6, 1e6])
def test_estimated_scale_makes_the_result_scale_free(capture, reconstructed, factor) -> None:
    base = reconstructed()
    scaled_capture = {
        "measurements": capture["measurements"].astype(np.float64) * factor,
        "mask": capture["mask"],
        "ground_truth": capture["ground_truth"].astype(np.float64) * factor,
    }
    scaled = engine.reconstruct(_spec(precision="float64"), scaled_capture)
    assert abs(scaled.report.metrics.psnr - base.report.metrics.psnr) < 0.1
    assert scaled.report.model["data_scale"] == pytest.approx(
        base.report.model["data_scale"] * factor, rel=1e-4
    )


def test_single_snapshot_given_as_2d(capture) -> None:
    inputs = {"measurements": capture["measurements"][0], "mask": capture["mask"]}
    result = engine.reconstruct(SPEC, inputs)
    assert result.array.shape == (8, 48, 48)
    assert result.report.metrics is None


def test_integer_inputs_are_accepted(capture) -> None:
    inputs = {
        "measurements": np.round(capture["measurements"]).astype(np.uint16),
        "mask": capture["mask"].astype(np.uint8),
        "ground_truth": capture["ground_truth"],
    }
    result = engine.reconstruct(_spec(data_scale=255.0), inputs)
    assert result.report.metrics.psnr > 24.5


def test_all_zero_measurements_give_zeros(capture) -> None:
    inputs = {"measurements": np.zeros_like(capture["measurements"]), "mask": capture["mask"]}
    result = engine.reconstruct(SPEC, inputs)
    assert np.all(result.array == 0)
    assert "all zero" in result.report.model["data_scale_reason"]


def test_pixels_never_exposed_are_reported_and_finite(capture) -> None:
    mask = capture["mask"].copy()
    mask[:, :5, :] = 0
    inputs = {**capture, "mask": mask}
    inputs["measurements"] = (inputs["ground_truth"].reshape(2, 8, 48, 48) * mask[None]).sum(1)
    result = engine.reconstruct(_spec(data_scale=255.0), inputs)
    assert np.all(np.isfinite(result.array))
    expected = int(np.count_nonzero(mask.sum(0) == 0))
    assert expected >= 5 * 48
    assert result.report.model["unobserved_pixels"] == expected
    assert any("zero in every sub-frame" in w for w in result.report.warnings)


def test_nan_is_refused_with_role_and_index(capture) -> None:
    meas = capture["measurements"].copy()
    meas[1, 3, 4] = np.nan
    with pytest.raises(InputProblem) as err:
        engine.reconstruct(SPEC, {"measurements": meas, "mask": capture["mask"]})
    assert err.value.role == "measurements"
    assert "index [1, 3, 4]" in err.value.detail


@pytest.mark.parametrize(
    ("inputs", "role", "phrase"),
    [
        (lambda c: {"measurements": c["measurements"]}, "mask", "'mask' is missing"),
        (lambda c: {**c, "mask": c["mask"][:, :40]}, "measurements", "same (H, W)"),
        (lambda c: {**c, "ground_truth": c["ground_truth"][:8]}, "ground_truth", "(K*T, H, W)"),
        (lambda c: {**c, "codes": c["mask"]}, "codes", "unknown input role"),
        (lambda c: {**c, "mask": c["mask"][0]}, "mask", "must be 3-D"),
    ],
)
def test_inconsistent_inputs_are_refused(capture, inputs, role: str, phrase: str) -> None:
    with pytest.raises(InputProblem) as err:
        engine.reconstruct(SPEC, inputs(capture))
    assert err.value.role == role
    assert phrase in err.value.detail


def test_progress_is_reported_up_to_one(capture) -> None:
    seen: list[float] = []
    engine.reconstruct(SPEC, capture, progress=seen.append)
    assert seen == sorted(seen) and seen[-1] == 1.0 and len(seen) >= 2


def test_tolerance_stops_early(capture) -> None:
    result = engine.reconstruct(_spec(tol=5e-2, max_iter=200), capture)
    assert result.report.solver.iterations < 200
    assert "tol" in result.report.solver.stop_reason


def test_noise_level_given_to_the_fast_mode_picks_pdhg_with_the_discrepancy_weight() -> None:
    capture = simulate_coded_exposure(
        snapshots=1, frames_per_snapshot=8, height=32, width=32, seed=4, noise_rms=0.05
    )
    truth_meas = (capture["ground_truth"].reshape(1, 8, 32, 32) * capture["mask"][None]).sum(1)
    sigma = float(np.std(capture["measurements"] - truth_meas))
    result = engine.reconstruct(_spec(data_scale=255.0, noise_sigma=sigma, prior="tv"), capture)
    model = result.report.model
    assert model["solver"] == "pdhg"
    assert "discrepancy principle" in model["weight_reason"]
    history = result.report.solver.objective_history
    assert history and all(np.isfinite(history))  # PDHG minimises an objective: it is reported
    # the data are fitted to the noise, not beyond: ||Ax - y|| ~ sigma sqrt(m)
    target = sigma * np.sqrt(32 * 32)
    fit = result.report.residual * np.linalg.norm(capture["measurements"])
    assert 0.8 * target <= fit <= 1.0001 * target
    gap = engine.reconstruct(_spec(data_scale=255.0, prior="tv"), capture)  # GAP-TV
    assert np.all(result.array >= 0)
    assert result.report.metrics.psnr > gap.report.metrics.psnr - 1.0


def test_pdhg_without_a_weight_or_noise_level_is_refused(capture) -> None:
    with pytest.raises(InputProblem, match=r"needs recon\.weight or recon\.noise_sigma"):
        engine.reconstruct(_spec(solver="pdhg"), capture)


def test_plain_gap_also_recovers(capture) -> None:
    """GAP without acceleration (the other published variant) through the solver API."""
    import jax.numpy as jnp

    from engine.operators import CodedExposure
    from engine.solvers import gap_tv

    y = jnp.asarray(capture["measurements"] / 255.0)
    op = CodedExposure(jnp.asarray(capture["mask"]), snapshots=y.shape[0])
    plain, trace = gap_tv(op, y, 0.3, 5, max_iter=80, accelerate=False)
    truth = capture["ground_truth"] / 255.0
    psnr = 10 * np.log10(truth.max() ** 2 / np.mean((np.asarray(plain) - truth) ** 2))
    assert trace.solver == "gap"
    assert psnr > 22.0


@pytest.mark.parametrize("prior", ["tv_3d", "dct_3d", "wavelet_3d"])
def test_every_prior_beats_the_back_projection(capture, prior: str) -> None:
    result = engine.reconstruct(_spec(data_scale=255.0, prior=prior), capture)
    mask, meas, truth = capture["mask"], capture["measurements"], capture["ground_truth"]
    naive = np.repeat(meas / np.maximum(mask.sum(0), 1), 8, axis=0)
    naive_psnr = 10 * np.log10(truth.max() ** 2 / np.mean((naive - truth) ** 2))
    assert np.all(np.isfinite(result.array))
    assert result.report.model["prior"] == prior
    # measured on this scene: tv_3d 24.4, dct_3d 23.9, wavelet_3d 21.0 dB; back-projection 19.2
    assert result.report.metrics.psnr > naive_psnr + 1.0


def test_auto_models_static_pixels_once() -> None:
    capture = simulate_coded_exposure(
        snapshots=2, frames_per_snapshot=8, height=64, width=64, seed=0
    )
    auto = engine.reconstruct(_spec(data_scale=255.0), capture)
    plain = engine.reconstruct(_spec(data_scale=255.0, prior="tv"), capture)
    truth = capture["ground_truth"]
    truly_static = np.ptp(truth, axis=0) == 0
    fraction = auto.report.model["static_fraction"]
    assert 0.3 < fraction <= truly_static.mean()  # measured 0.55 of 0.76 truly static
    assert "not re-estimated per frame" in auto.report.model["static_reason"]
    # static pixels come out as one constant over every frame, the true one
    constant = np.ptp(auto.array, axis=0) == 0
    assert constant.mean() >= fraction
    np.testing.assert_allclose(auto.array[:, constant], truth[:, constant], atol=1e-3)
    assert auto.report.metrics.psnr >= plain.report.metrics.psnr  # measured +0.05 dB
    assert "static_fraction" not in plain.report.model


def test_one_snapshot_has_no_static_pixels(capture) -> None:
    single = {"measurements": capture["measurements"][:1], "mask": capture["mask"]}
    result = engine.reconstruct(SPEC, single)
    assert result.report.model["static_fraction"] == 0.0
    assert "cannot tell" in result.report.model["static_reason"]


def test_motion_compensated_rounds_beat_plain_gap_tv() -> None:
    capture = simulate_coded_exposure(
        snapshots=1, frames_per_snapshot=8, height=64, width=64, seed=0
    )
    plain = engine.reconstruct(_spec(data_scale=255.0, prior="tv"), capture)
    motion = engine.reconstruct(_spec(data_scale=255.0, prior="tv_motion"), capture)
    assert len(motion.report.model["flow_rounds"]) == 2
    assert motion.report.solver.iterations == 3 * plain.report.solver.iterations
    assert motion.report.metrics.psnr > plain.report.metrics.psnr  # measured 26.82 vs 26.59 dB


def test_the_prior_asked_for_by_name_runs_its_rounds_under_any_budget(capture) -> None:
    result = engine.reconstruct(
        _spec(data_scale=255.0, prior="nonlocal_lowrank", time_budget_s=1e-3), capture
    )
    model = result.report.model
    assert model["quality_mode"] is True and model["quality"] == "balanced"
    assert model["prior_reason"] == "requested"
    assert model["nonlocal"]["rounds"] == 1 and model["nonlocal"]["schedule_shortened_for_budget"]
