"""p2c2's GAP run length by hold-out (engine.systems.p2c2.choose_iterations): on still noisy
scenes, where the long runs fit the noise and land below the upsampled coarse level, a shorter
run is chosen and gains; on noise-free panning scenes, which need the long runs, the default
stands; the choice rule keeps its default unless a candidate is better beyond the noise of the
score."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import engine
from api_schemas import parse_spec
from engine.auto.holdout import choose_over_default, held_out_split
from engine.systems.p2c2 import GAP_ITERATIONS, NONLOCAL
from scenes.zoo import Member
from scenes.zoo_captures import case, psnr

STILL_NOISY = [Member("smooth", "static", 0.0, 0.0, 0.02, s) for s in (3, 4)]
# noise-free: with 2 % noise a smooth panning member (smooth, 1 px @ 200, seed 6) is predicted
# better by 5 iterations and loses 1.5 dB against 40; see the closing note
PANNING = [
    Member("natural", "translate", 2.0, 30.0, 0.0, 5),
    Member("smooth", "translate", 1.0, 200.0, 0.0, 6),
]


def _run(c, **recon):
    return engine.reconstruct(parse_spec({"model": c.model, "recon": recon}), c.arrays)


def test_still_noisy_scenes_get_a_shorter_run_and_gain_over_the_default() -> None:
    for member in STILL_NOISY:
        c = case("p2c2", member)
        chosen, fixed = _run(c), _run(c, max_iter=GAP_ITERATIONS)
        assert chosen.report.model["iterations"] < GAP_ITERATIONS, member
        gain = psnr(chosen.array, c.truth) - psnr(fixed.array, c.truth)
        assert gain > 1.5, (member, gain)


def test_panning_scenes_keep_the_long_runs() -> None:
    for member in PANNING:
        c = case("p2c2", member)
        chosen = _run(c)
        model = chosen.report.model
        assert model["iterations"] == GAP_ITERATIONS, (member, model["iterations_scores"])
        assert "the default" in model["iterations_reason"]
        assert psnr(chosen.array, c.truth) > psnr(c.baseline, c.truth) + 1.0, member


def test_max_iter_given_is_used_as_given() -> None:
    c = case("p2c2", STILL_NOISY[0])
    model = _run(c, max_iter=7).report.model
    assert model["iterations"] == 7
    assert model["iterations_reason"] == "given by recon.max_iter"
    assert "iterations_scores" not in model


def test_the_choice_keeps_its_default_unless_beaten_beyond_the_noise() -> None:
    rng = np.random.default_rng(0)
    y = jnp.asarray(rng.standard_normal(4000), jnp.float32)
    split = held_out_split(y)
    assert 300 < split.count < 500
    noise = rng.standard_normal(4000)

    def predict(error: float):
        return y + jnp.asarray(error * noise, jnp.float32)

    same = choose_over_default({"a": predict(0.1), "b": predict(0.1)}, y, split, "b")
    assert same.chosen == "b"
    # a candidate better by far less than the spread of the paired difference: default
    jitter = jnp.asarray(rng.standard_normal(4000) * 0.1, jnp.float32)
    close = choose_over_default({"a": y + jitter * 0.999, "b": predict(0.1)}, y, split, "b")
    assert close.chosen == "b" and "within the noise" in close.reason
    clear = choose_over_default({"a": predict(0.01), "b": predict(0.1)}, y, split, "b")
    assert clear.chosen == "a"
    assert clear.scores["a"] < clear.scores["b"]


def test_a_candidate_that_is_not_finite_is_left_out() -> None:
    y = jnp.asarray(np.random.default_rng(1).standard_normal(2000), jnp.float32)
    split = held_out_split(y)
    broken = y.at[:].set(jnp.nan)
    choice = choose_over_default({"a": broken, "b": y + 0.1}, y, split, "b")
    assert choice.chosen == "b" and "a: not finite" in choice.reason
    assert set(choice.scores) == {"b"}
    choice = choose_over_default({"a": y + 0.1, "b": broken}, y, split, "b")
    assert choice.chosen == "a" and np.isfinite(choice.scores["a"])


def test_progress_moves_while_the_hold_out_fits_run() -> None:
    # the hold-out fits are most of a p2c2 job: its bar moves through them, then the final run
    from engine.systems.p2c2 import ITERATION_CHOICES, holdout_share

    seen: list[float] = []
    c = case("p2c2", PANNING[0])
    result = engine.reconstruct(parse_spec({"model": c.model}), c.arrays, progress=seen.append)
    assert result.report.model["iterations"] in ITERATION_CHOICES
    during = [p for p in seen if p <= holdout_share() + 1e-9]
    assert len(during) >= len(ITERATION_CHOICES) and 0 < during[0] < holdout_share()
    assert seen == sorted(seen) and seen[-1] == 1.0, seen


# still textured members of the zoo (natural and piecewise-constant, 1 % noise, the sample of
# seed 100's members 7 and 17): the hold-out keeps the non-local candidate, which measured
# +2.14 and +2.56 dB over upsampling there (+0.64 and +0.46 without it)
STILL_TEXTURED = [
    Member("natural", "static", 0.0, 90.0, 0.01, 155294652),
    Member("shapes", "static", 0.0, 200.0, 0.01, 192824038),
]


def test_still_textured_scenes_keep_the_non_local_rounds_and_gain_over_upsampling() -> None:
    for member in STILL_TEXTURED:
        c = case("p2c2", member)
        result = _run(c)
        model = result.report.model
        assert model["nonlocal_rounds"] is True, (member, model["iterations_scores"])
        assert NONLOCAL in model["iterations_scores"]
        gain = psnr(result.array, c.truth) - psnr(c.baseline, c.truth)
        assert gain > 1.5, (member, gain)


def test_paired_z_is_the_mean_difference_in_standard_errors() -> None:
    from engine.auto.holdout import paired_z

    rng = np.random.default_rng(2)
    default = rng.random(10_000)
    diff = rng.normal(-0.01, 0.1, 10_000)
    expected = diff.mean() / (diff.std(ddof=1) / np.sqrt(diff.size))
    assert paired_z(default + diff, default) == pytest.approx(expected)
    assert paired_z(default, default + diff) == pytest.approx(-expected)
    # no spread: the sign alone
    flat = np.zeros(100)
    assert paired_z(flat - 1.0, flat) == -np.inf
    assert paired_z(flat + 1.0, flat) == np.inf
    assert paired_z(flat, flat) == 0.0
    assert paired_z([0.5], [1.0]) == -np.inf
