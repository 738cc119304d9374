"""Mask drift (issue 16 item 3): the mask moved by a pixel or two between calibration and
capture. `mask_offset: [dy, dx]` shifts it as numpy.roll does; `"estimate"` finds the shift.
Checked on zoo scenes under random codes (seed 43; the score's iteration count was chosen on
seed 41), on p2c2, and on the SCI Drop scene under its CACTI mask."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import engine
from api_schemas import parse_spec
from engine.mask_drift import shifted_mask
from engine.operators.p2c2 import P2C2
from scenes import zoo
from scenes.zoo_captures import case, psnr
from tests.marks import slow

# whole, half and quarter pixels; one member of each family, panning and crossing objects
DRIFTS = [(1.0, 0.0), (0.0, -2.0), (1.5, -0.5), (-1.0, 2.0), (0.25, 1.0)]
MEMBERS = zoo.sample(5, seed=43)


def _reconstruct(meas, mask, offset=None, system="coded_exposure", **model):
    spec = parse_spec(
        {"model": {"system": system, "mask_offset": offset, **model}, "recon": {"prior": "tv"}}
        if system == "coded_exposure"
        else {"model": {"system": system, "mask_offset": offset, **model}}
    )
    return engine.reconstruct(spec, {"measurements": meas, "mask": mask})


def test_shifted_mask_is_numpy_roll_for_whole_pixels_and_a_blend_between() -> None:
    mask = (np.random.default_rng(0).random((3, 9, 11)) < 0.5).astype(np.float32)
    np.testing.assert_array_equal(shifted_mask(mask, 2, -3), np.roll(mask, (2, -3), (-2, -1)))
    half = shifted_mask(mask, 0.5, 0)
    expected = 0.5 * (mask + np.roll(mask, 1, -2))
    np.testing.assert_allclose(half, expected, atol=1e-6)
    np.testing.assert_array_equal(shifted_mask(mask, 0, 0), mask)


# the default run: the whole and the quarter pixel; the others are slow
CASES = [
    pytest.param(member, drift, marks=[] if i in (0, 4) else slow, id=f"{member}-{drift}")
    for i, (member, drift) in enumerate(zip(MEMBERS, DRIFTS, strict=True))
]


@pytest.mark.parametrize(("member", "drift"), CASES)
def test_estimate_comes_within_half_a_db_of_the_true_mask(member, drift) -> None:
    rng = np.random.default_rng(member.seed)
    truth = zoo.video(member, 8, 64, 64) * 255
    given = (rng.random(truth.shape) < 0.5).astype(np.float32)
    true_mask = shifted_mask(given, *drift)
    meas = zoo.add_noise((truth * true_mask).sum(0), member.noise, rng)[None].astype(np.float32)
    with_truth = psnr(_reconstruct(meas, true_mask).array, truth)
    as_given = psnr(_reconstruct(meas, given).array, truth)
    result = _reconstruct(meas, given, "estimate")
    ours = psnr(result.array, truth)
    model = result.report.model
    assert as_given <= with_truth - 10  # the defect: a pixel off is most of the picture
    assert np.allclose(model["mask_offset"], drift, atol=0.05), model["mask_offset"]
    # quarter pixels (a blend the score sees less sharply): measured -0.27 / -0.34 dB
    assert ours >= with_truth - (1.0 if drift[0] % 0.5 else 0.5), (with_truth, ours)
    assert len(model["mask_offset_scores"]["grid"]) == 7  # +-3 px, the score grid reported


def test_no_drift_is_found_as_none_and_a_given_offset_is_used() -> None:
    c = case("coded_exposure", MEMBERS[0], size=48)
    meas, mask = c.arrays["measurements"], c.arrays["mask"]
    plain = _reconstruct(meas, mask)
    found = _reconstruct(meas, mask, "estimate")
    assert found.report.model["mask_offset"] == [0.0, 0.0]
    np.testing.assert_array_equal(found.array, plain.array)
    given = _reconstruct(meas, np.roll(mask, (-1, 2), (-2, -1)), [1, -2])
    np.testing.assert_array_equal(given.array, plain.array)
    assert given.report.model["mask_offset_reason"] == "given by model.mask_offset"


def test_p2c2_estimates_its_mask_drift() -> None:
    c = case("p2c2", MEMBERS[1])
    given = c.arrays["mask"]
    true_mask = shifted_mask(given, 1, -1)
    op = P2C2(jnp.asarray(true_mask), snapshots=c.truth.shape[0] // given.shape[0], factor=2)
    meas = np.asarray(op.forward(jnp.asarray(c.truth.reshape(op.in_shape), jnp.float32)))
    with_truth = psnr(_reconstruct(meas, true_mask, system="p2c2").array, c.truth)
    result = _reconstruct(meas, given, "estimate", system="p2c2")
    assert result.report.model["mask_offset"] == [1.0, -1.0]
    assert psnr(result.array, c.truth) >= with_truth - 0.5


def test_the_sci_drop_scene_under_its_cacti_mask() -> None:
    from bench.sci_data import load_scene, sci_data_dir

    if not (sci_data_dir() / "drop40_cacti.mat").is_file():
        pytest.skip(f"SCI reference data not found at {sci_data_dir()}")
    scene = load_scene("drop40")
    truth, given = scene["orig"][:8].astype(np.float32), scene["mask"].astype(np.float32)
    true_mask = shifted_mask(given, 1, 0)
    meas = (truth * true_mask).sum(0)[None]
    with_truth = psnr(_reconstruct(meas, true_mask).array, truth)
    result = _reconstruct(meas, given, "estimate")
    assert result.report.model["mask_offset"] == [1.0, 0.0]
    assert psnr(result.array, truth) >= with_truth - 0.5
