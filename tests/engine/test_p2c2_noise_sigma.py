"""p2c2 given recon.noise_sigma (engine.systems.p2c2_discrepancy): its GAP runs stop where the fit
misses the measurements by the noise. Smooth still fields at 1-2 % noise, which the hold-out
alone runs too long (their fit ends at the noise), gain over that run and over the upsampled
reading; a noise-free pan keeps its panning image and its long runs; the bisection finds the
shortest length that fits; noise_sigma with max_iter is refused."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from api_schemas import parse_spec
from api_schemas.errors import InputProblem
from engine.systems.p2c2_discrepancy import RUN_LENGTHS, discrepancy_length, noise_target
from scenes.zoo import Member
from scenes.zoo_captures import added_noise_sigma, case, psnr
from tests.marks import slow

# smooth still fields with noise, other seeds than the zoo samples the lengths were looked at
# on (11, 100, 300); measured: over the hold-out's run alone +2.59, -0.24, +2.88 dB, over the
# upsampled reading +0.84, +1.14, +3.16
SMOOTH_STILLS = [
    Member("smooth", "static", 0.0, 0.0, noise, seed)
    for noise, seed in ((0.01, 7), (0.02, 8), (0.01, 9))
]


def _run(c, **recon):
    spec = {"model": c.model, "recon": {**c.recon, **recon}}
    return engine.reconstruct(parse_spec(spec), c.arrays)


def _given_over_alone(member: Member) -> float:
    """p2c2 given the added noise's level against p2c2 left to its hold-out, on one member:
    the given run stops no later, at the discrepancy principle's length, gains 0.5 dB over
    upsampling and loses at most 0.5 dB to the hold-out's run; returns its dB over that run."""
    c = case("p2c2", member)
    given, alone = _run(c, noise_sigma=added_noise_sigma(c)), _run(c)
    model = given.report.model
    assert model["iterations"] <= alone.report.model["iterations"], member
    assert "discrepancy principle" in model["iterations_reason"]
    found = model["discrepancy"]
    assert (
        found["relative_residuals"][str(model["iterations"])] <= (found["target_relative_residual"])
    )
    ours = psnr(given.array, c.truth)
    assert ours >= psnr(c.baseline, c.truth) + 0.5, member
    over_alone = ours - psnr(alone.array, c.truth)
    assert over_alone >= -0.5, member
    return over_alone


def test_a_given_noise_level_stops_the_run_before_it_fits_the_noise() -> None:
    _given_over_alone(SMOOTH_STILLS[0])


@slow
def test_a_given_noise_level_stops_the_runs_before_they_fit_the_noise() -> None:
    over_alone = [_given_over_alone(member) for member in SMOOTH_STILLS]
    assert np.mean(over_alone) >= 1.5, over_alone


def test_a_noise_free_pan_keeps_its_panning_image() -> None:
    c = case("p2c2", Member("smooth", "translate", 1.0, 200.0, 0.0, 6))
    given = _run(c, noise_sigma=1e-4 * float(np.sqrt(np.mean(c.arrays["measurements"] ** 2))))
    assert given.report.model["global_translation"]["used"]
    assert psnr(given.array, c.truth) > psnr(c.baseline, c.truth) + 3.0


def test_the_bisection_finds_the_shortest_length_that_fits() -> None:
    residuals = {n: 1.0 / n for n in RUN_LENGTHS}
    for target in (1.0, 0.3, 0.11, 0.05, 0.026, 0.025):
        calls: list[int] = []
        length, measured = discrepancy_length(
            lambda n, c=calls: c.append(n) or residuals[n], target
        )
        assert length == min(n for n in RUN_LENGTHS if residuals[n] <= target), target
        assert len(calls) == len(set(calls)) <= int(np.ceil(np.log2(len(RUN_LENGTHS)))) + 1
        assert measured == {n: residuals[n] for n in calls}
    length, _ = discrepancy_length(lambda n: residuals[n], 0.01)  # none fits: the longest
    assert length == RUN_LENGTHS[-1]


def test_the_target_is_the_noise_over_the_linear_measurements() -> None:
    y = np.full((1, 4, 4), 2.0)
    linear = np.ones(y.shape, bool)
    linear[0, 0] = False
    assert noise_target(y, linear, 0.1) == pytest.approx(0.1 * np.sqrt(12) / np.sqrt(12 * 4.0))


def test_noise_sigma_with_max_iter_is_refused() -> None:
    with pytest.raises(InputProblem, match=r"noise_sigma and recon\.max_iter both set"):
        parse_spec({"model": {"system": "p2c2"}, "recon": {"noise_sigma": 0.01, "max_iter": 10}})
