"""flexible_voxels: the multi-resolution order, rebinning, the motion-aware merge, its non-local
refinement, bad input."""

import functools

import numpy as np
import pytest

import engine
from api_schemas import InputProblem, parse_spec
from engine.metrics import psnr_per_frame
from engine.operators.flexible_voxels import multiresolution_order
from engine.systems.flexible_voxels_refine import pinned_pixels
from scenes import simulate_flexible_voxels
from tests.marks import slow

SPEC = {"model": {"system": "flexible_voxels", "block": 4}}


@pytest.mark.parametrize("block", [2, 4, 8])
def test_every_bin_of_every_factor_is_spread_evenly(block: int) -> None:
    order = multiresolution_order(block)
    k = block * block
    assert sorted(order.ravel()) == list(range(k))
    for r in [d for d in range(1, k + 1) if k % d == 0]:
        length = k // r
        for q in range(r):
            rows, cols = np.nonzero(order // length == q)
            # length pixels per bin, one in each cell of a regular sub-grid of the block
            cell = (
                int(np.sqrt(k // length)) if int(np.sqrt(k // length)) ** 2 == k // length else None
            )
            if cell is not None:
                cells = {(r_ // cell, c_ // cell) for r_, c_ in zip(rows, cols, strict=True)}
                assert len(cells) == length


def test_the_seed_order_for_two_by_two() -> None:
    np.testing.assert_array_equal(multiresolution_order(2), [[0, 2], [3, 1]])


def test_a_static_scene_is_read_at_full_resolution_exactly() -> None:
    capture = simulate_flexible_voxels(speed_px=0.0)
    result = engine.reconstruct(SPEC, capture)
    assert np.all(result.extras["interpretation_map"] == 1)
    np.testing.assert_allclose(result.array, capture["ground_truth"], atol=1e-3)


@functools.cache
def _disc(seed: int):
    """A disc crossing a still background at 1 px a sub-frame, and its reconstruction (each
    one's search and refinements take 10-20 s: reconstructed once for every test)."""
    capture = simulate_flexible_voxels(speed_px=1.0, seed=seed)
    return capture, engine.reconstruct(SPEC, capture)


@pytest.fixture(scope="module")
def fast_object():
    return _disc(0)


def test_motion_aware_video_beats_every_single_interpretation(fast_object) -> None:
    capture, result = fast_object
    truth = capture["ground_truth"]
    peak = truth.max()
    merged = psnr_per_frame(result.array, truth, peak).mean()
    singles = {
        name: psnr_per_frame(a, truth, peak).mean()
        for name, a in result.extras.items()
        if name.startswith("interpretation_r")
    }
    assert len(singles) == 5  # r = 1, 2, 4, 8, 16
    # measured 25.75 dB against the best single (r = 4) at 25.46
    assert merged > max(singles.values()) + 0.1
    assert result.report.residual < 1e-6  # every measured pixel is kept exactly


# seed 2 (+1.52 dB measured) left out to keep the suite short (each capture 10-20 s); seed 1
# only in the slow run (seed 0's capture is the one the tests above share)
@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=slow)])
def test_the_non_local_refinement_beats_the_merge_it_starts_from(seed: int) -> None:
    capture, result = _disc(seed)
    truth = capture["ground_truth"]

    def db(video):
        return psnr_per_frame(video, truth, truth.max()).mean()

    # measured +1.31 / +1.65 / +1.52 dB over the merge (26.20 / 26.94 / 25.96 dB)
    assert db(result.array) > db(result.extras["merge"]) + 1.0
    assert result.report.model["refinement"] == "gap_nonlocal_lowrank"
    # the background the disc never crosses is pinned at its full-resolution reading
    assert 0.5 < result.report.model["refinement_pinned_fraction"] < 0.9
    assert result.report.residual < 1e-6  # a last projection puts every measurement back


def test_quality_fast_is_the_merge_alone(fast_object) -> None:
    capture, refined = fast_object
    fast = engine.reconstruct({**SPEC, "recon": {"quality": "fast"}}, capture)
    np.testing.assert_array_equal(fast.array, refined.extras["merge"])
    assert fast.report.model["refinement"] is None
    assert "quality fast" in fast.report.model["refinement_reason"]


def test_quality_best_is_refused_for_flexible_voxels() -> None:
    with pytest.raises(InputProblem, match="it has no 'best'"):
        parse_spec({**SPEC, "recon": {"quality": "best"}})


def test_pinned_pixels_are_full_resolution_alike_in_every_frame_with_their_neighbours() -> None:
    k, frames = 4, 2
    choice = np.ones((frames, 16, 16), int)
    choice[:, 8, 8] = 4  # one pixel read faster: its 5 x 5 neighbourhood is not pinned
    merged = np.zeros((frames * k, 16, 16))
    merged[k:, 0, 15] = 1.0  # full resolution in both frames but not alike: not pinned
    mask, value = pinned_pixels(choice, merged, k)
    assert not mask[6:11, 6:11].any() and mask[5, 5] and mask[11, 11]
    assert not mask[0, 15] and mask[0, 0]  # the frame's border does not erode the pins
    np.testing.assert_array_equal(value, merged[0])


def test_the_map_says_which_interpretation_each_region_used(fast_object) -> None:
    _, result = fast_object
    choice = result.extras["interpretation_map"]
    assert choice.shape == (2, 64, 64)
    assert set(np.unique(choice)) <= {1, 2, 4, 8, 16}
    # the background far from the disc's path is static: full resolution there
    assert np.all(choice[:, :8, :] == 1)
    # on the path of the disc the fastest reading is used
    assert np.any(choice[:, 28:36, 20:40] == 16)
    shares = result.report.model["share_of_pixels_per_interpretation"]
    assert sum(shares.values()) == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("model", "phrase"),
    [
        ({"block": 3}, "block 3 is not a power of two"),
        ({"block": 2, "firing_order": [[0, 1], [1, 3]]}, "must be a permutation of 0..3"),
        ({"block": 2, "firing_order": [[0, 1, 2, 3]]}, "must be 2 x 2"),
    ],
)
def test_bad_firing_orders_are_refused(model, phrase: str) -> None:
    with pytest.raises(InputProblem, match=phrase):
        parse_spec({"model": {"system": "flexible_voxels", **model}})


def test_frames_not_divisible_by_the_block_are_refused() -> None:
    with pytest.raises(InputProblem, match="not divisible by the block 4"):
        engine.reconstruct(SPEC, {"measurements": np.zeros((2, 30, 32), np.float32)})


def test_the_motion_evidence_tells_still_captures_from_moving_ones() -> None:
    """At F = 1 nothing compares frames: the firing order's signature must. Over zoo samples
    that MOTION_Z was not fitted on (seeds 31-33), every still capture scores below it, every
    panning smooth field above, and the moving members mostly above."""
    from engine.operators.flexible_voxels import FlexibleVoxelSampling
    from engine.systems.flexible_voxels import MOTION_Z, motion_evidence
    from scenes import zoo
    from scenes.zoo_captures import flexible_voxels as capture_of

    op = FlexibleVoxelSampling(multiresolution_order(4), 1, 64, 64)
    scores: dict[str, list[float]] = {"static": [], "pan_smooth": [], "moving": []}
    for seed in (31, 32, 33):
        for member in zoo.sample(18, seed):
            z = float(motion_evidence(op, capture_of(member).arrays["measurements"])[0])
            if member.motion == "static":
                scores["static"].append(z)
            else:
                scores["moving"].append(z)
                if member.motion == "translate" and member.family == "smooth":
                    scores["pan_smooth"].append(z)
    assert len(scores["static"]) >= 9 and len(scores["pan_smooth"]) >= 3
    assert max(scores["static"]) < MOTION_Z
    assert min(scores["pan_smooth"]) > MOTION_Z
    assert np.median(scores["moving"]) > MOTION_Z


def test_the_report_says_which_frames_showed_motion(fast_object) -> None:
    _, result = fast_object
    model = result.report.model
    assert len(model["motion_evidence"]) == 2  # the fixture's two frames
    assert "frame 0: moving" in model["merge_reason"]
    assert "frame 1: moving" in model["merge_reason"]
    assert "under 16 pixels (one block) is read at r = 1" in model["merge_reason"]


def test_a_region_read_faster_smaller_than_a_block_is_read_at_full_resolution() -> None:
    from engine.systems.flexible_voxels import _without_specks

    choice = np.ones((2, 16, 16), np.int64)
    choice[0, 1:4, 1:4] = 4  # 9 pixels, under a 4x4 block's 16: a speck
    choice[0, 8:12, 8:12] = 2  # 16 pixels, 8-connected to nothing else: kept
    choice[1, 0, 0:15] = 16  # 15 pixels
    choice[1, 1, 15] = 8  # and its diagonal neighbour: one region of 16, kept
    out = _without_specks(choice, 16)
    assert np.all(out[0, 1:4, 1:4] == 1)
    np.testing.assert_array_equal(out[0, 8:12, 8:12], 2)
    np.testing.assert_array_equal(out[1], choice[1])


@slow
def test_still_photographs_at_noise_lose_nothing_to_the_full_resolution_reading() -> None:
    """A still scene's left-out scores pick r > 1 on a few scattered pixels of texture, and
    the refinement around them lost up to 1.5 dB to the capture read at r = 1 (zoo seeds 100
    and 23); on the still, noisy, textured members of samples that nothing was fitted on
    (seeds 40-42; before specks were read at r = 1: natural n0.01 members of seeds 40 and 42
    -0.11 and -0.06 dB)."""
    from scenes import zoo
    from scenes.zoo_captures import flexible_voxels as capture_of
    from scenes.zoo_captures import psnr

    members = [
        m
        for seed in (40, 41, 42)
        for m in zoo.sample(18, seed)
        if m.motion == "static" and m.noise > 0 and m.family != "smooth"
    ]
    assert len(members) >= 8
    for member in members:
        c = capture_of(member)
        result = engine.reconstruct(parse_spec({"model": c.model, "recon": c.recon}), c.arrays)
        still = np.repeat(c.arrays["measurements"], 16, axis=0)
        assert psnr(result.array, c.truth) >= psnr(still, c.truth) - 0.05, member.label()
