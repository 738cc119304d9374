"""Colour coded exposure (issue 16 item 6): a Bayer mosaic reconstructed at full resolution with
colour-coupled 3-D TV, against the published pipeline (each Bayer plane its own quarter-
resolution GAP-TV, then bilinear demosaicking). Colour scenes seeds 10-14 (moving crops of
scikit-image's colour photographs, 0.5-2 px per sub-frame, all four patterns, 0 and 1 % noise);
the constants were fitted on seeds 0-5."""

from __future__ import annotations

import numpy as np
import pytest

import engine
from api_schemas import InputProblem, parse_spec
from engine.colour import (
    PATTERNS,
    bilinear_demosaic,
    block_demosaic,
    colour_mask,
    colour_of_pixels,
)
from engine.systems.coded_exposure_colour_panning import sensor_window
from scenes.colour import (
    colour_object_video,
    colour_video,
    mosaic_capture,
    per_plane_baseline,
    per_plane_p2c2_baseline,
)
from scenes.zoo_captures import psnr
from tests.marks import slow

SEEDS = range(10, 15)
ORDER = ["RGGB", "GRBG", "GBRG", "BGGR"]


def _member(seed: int):
    pattern = ORDER[seed % 4]
    video = colour_video(seed, 8, 64, speed=[0.5, 1, 2][seed % 3], direction_deg=40 * seed)
    return pattern, mosaic_capture(video * 255, pattern, seed, noise=[0.0, 0.01][seed % 2])


def _colour(pattern: str, quality: str = "auto"):
    return parse_spec(
        {"model": {"system": "coded_exposure", "bayer": pattern}, "recon": {"quality": quality}}
    )


@pytest.fixture(scope="module")
def fast_members() -> dict:
    """Each member's (pattern, capture, the colour GAP alone): two tests compare against it."""
    out = {}
    for seed in SEEDS:
        pattern, capture = _member(seed)
        out[seed] = pattern, capture, engine.reconstruct(_colour(pattern, "fast"), capture)
    return out


def test_full_resolution_colour_beats_per_plane_gap_tv_and_demosaicking(fast_members) -> None:
    # the colour GAP alone (recon.quality fast: no panning candidate)
    gains = {}
    for seed in SEEDS:
        pattern, capture, result = fast_members[seed]
        assert result.array.shape == (8, 64, 64, 3)
        truth = capture["ground_truth"]
        gains[seed] = psnr(result.array, truth) - psnr(per_plane_baseline(capture, pattern), truth)
        assert result.report.metrics.ssim is not None  # scored per frame and channel
    # measured: +1.0 to +2.0 dB, median +1.42 (seed 15, the bench's sixth: +4.9)
    assert min(gains.values()) >= 0.5 and np.median(list(gains.values())) >= 1.0, gains


def test_a_panning_colour_snapshot_is_reconstructed_as_one_moving_image(fast_members) -> None:
    # coded_exposure_colour_panning on the same members (its constants are p2c2_translation's
    # and coded_exposure_panning's, fitted on monochrome zoo seeds; the chroma factor the
    # colour GAP's): measured +5.0 / +10.4 / +5.5 / +7.3 dB over the colour GAP alone on
    # seeds 10, 11, 13, 14; seed 12's GAP reads a flow of 0.05 px, under the search's gate
    gains, used = {}, {}
    for seed in SEEDS:
        pattern, capture, fast = fast_members[seed]
        truth = capture["ground_truth"]
        auto = engine.reconstruct(_colour(pattern), capture)
        pan = auto.report.model["global_translation"]
        used[seed] = pan["used"]
        gains[seed] = psnr(auto.array, truth) - psnr(fast.array, truth)
        assert fast.report.model["global_translation"]["reason"].startswith("not tried")
        if pan["used"]:
            assert pan["z"] < -2 and np.all(np.isfinite(auto.array))
            assert "panning" in auto.report.solver.stop_reason
    assert sum(used.values()) >= 4, used
    assert all(gains[s] >= 3.0 for s in SEEDS if used[s]), gains
    assert all(gains[s] >= -0.01 for s in SEEDS), gains


@slow
def test_the_colour_pan_is_found_in_float64_too() -> None:
    # seed 11 (2 px a sub-frame at 80 degrees, 1 % noise); measured (1.98, 0.28) against
    # (1.97, 0.35) in float32
    pattern, capture = _member(11)
    spec = {"model": {"system": "coded_exposure", "bayer": pattern}}
    result = engine.reconstruct(parse_spec({**spec, "recon": {"precision": "float64"}}), capture)
    pan = result.report.model["global_translation"]
    assert pan["used"], pan["reason"]
    truth = 2.0 * np.array([np.sin(np.deg2rad(440)), np.cos(np.deg2rad(440))])
    assert np.linalg.norm(np.asarray(pan["velocity_px"]) - truth) < 0.3, pan["velocity_px"]
    assert result.array.dtype == np.float64 and np.all(np.isfinite(result.array))
    assert result.report.model["prior"].startswith("global_translation_colour")


@slow
def test_each_of_several_colour_snapshots_is_tried_as_its_own_pan() -> None:
    # snapshot 0 colour seed 13's pan (1 px a sub-frame), snapshot 1 colour_object_video 14,
    # under one code, 1 % noise: measured 26.96 -> 32.32 dB on the pan, the object's the same
    pattern = ORDER[13 % 4]
    videos = [colour_video(13, 8, 64, speed=1.0, direction_deg=520), colour_object_video(14)[0]]
    rng = np.random.default_rng([13, 7])
    mask = (rng.random((8, 64, 64)) < 0.5).astype(np.float32)
    colours = colour_of_pixels(pattern, 64, 64)
    meas = []
    for video in videos:
        seen = np.take_along_axis(video * 255, colours[None, :, :, None], axis=-1)[..., 0]
        clean = (mask * seen).sum(0)
        meas.append(clean + rng.normal(0, 0.01 * np.sqrt(np.mean(clean**2)), clean.shape))
    capture = {"measurements": np.stack(meas).astype(np.float32), "mask": mask}
    truth = np.concatenate(videos) * 255
    fast = engine.reconstruct(_colour(pattern, "fast"), capture)
    auto = engine.reconstruct(_colour(pattern), capture)
    pan = auto.report.model["global_translation"]
    assert pan["replaced_snapshots"] == [0], pan["reason"]
    assert len(pan["snapshots"]) == 2 and "one panning image each" in auto.report.model["prior"]
    np.testing.assert_array_equal(auto.array[8:], fast.array[8:])
    assert psnr(auto.array[:8], truth[:8]) >= psnr(fast.array[:8], truth[:8]) + 3.0


@pytest.mark.parametrize("side", [64, 130, 134, 258])
def test_the_panning_search_window_starts_on_a_whole_bayer_cell(side: int) -> None:
    # a window from an odd pixel would read the mosaic's colours shifted by one
    rows, cols = sensor_window((1, side, side + 4))
    for window, n in ((rows, side), (cols, side + 4)):
        assert window.start % 2 == 0 and window.stop - window.start == min(n, 128)
        assert abs((window.start + window.stop) / 2 - n / 2) <= 1


@slow
def test_an_object_crossing_a_still_colour_scene_keeps_the_colour_gap() -> None:
    # colour_object_video seeds 1 and 6: searched (their GAP's flow reads 0.7 and 0.2 px) and
    # refused at z -1.82 and -1.34; the result is the colour GAP's
    for seed in (1, 6):
        pattern = ORDER[seed % 4]
        video, _ = colour_object_video(seed)
        capture = mosaic_capture(video * 255, pattern, seed, noise=[0.0, 0.01][seed % 2])
        auto = engine.reconstruct(_colour(pattern), capture)
        pan = auto.report.model["global_translation"]
        assert pan["tried"] and not pan["used"], pan["reason"]
        fast = engine.reconstruct(_colour(pattern, "fast"), capture)
        np.testing.assert_allclose(auto.array, fast.array, rtol=1e-5, atol=1e-3)


@pytest.mark.parametrize("pattern", sorted(PATTERNS))
def test_the_pattern_is_read_row_by_row_from_pixel_0_0(pattern: str) -> None:
    colours = colour_of_pixels(pattern, 4, 4)
    letters = "".join("RGB"[c] for c in colours[:2, :2].ravel())
    assert letters == pattern
    mask = np.ones((2, 4, 4), np.float32)
    expanded = colour_mask(mask, pattern)  # index 3t + c
    np.testing.assert_array_equal(expanded.reshape(2, 3, 4, 4).sum(1), mask)
    red = np.zeros((4, 4, 3))
    red[..., 0] = 1.0
    demosaiced = bilinear_demosaic(np.where(colours == 0, 1.0, 0.0), pattern)
    np.testing.assert_allclose(demosaiced, red)  # a flat red scene comes back flat red


def test_colour_options_are_refused_where_not_modelled() -> None:
    with pytest.raises(InputProblem, match="a Bayer capture is reconstructed by GAP"):
        parse_spec(
            {"model": {"system": "coded_exposure", "bayer": "RGGB"}, "recon": {"prior": "tv_3d"}}
        )
    with pytest.raises(InputProblem, match="a Bayer capture is reconstructed by GAP"):
        parse_spec({"model": {"system": "p2c2", "bayer": "RGGB"}, "recon": {"prior": "dct_3d"}})
    for system in ("coded_exposure", "p2c2"):
        for sigma in (2.0, "estimate"):
            with pytest.raises(
                InputProblem, match=r"recon\.noise_sigma is not used with model\.bayer"
            ):
                parse_spec(
                    {"model": {"system": system, "bayer": "GBRG"}, "recon": {"noise_sigma": sigma}}
                )
    with pytest.raises(InputProblem, match="Extra inputs are not permitted"):
        parse_spec({"model": {"system": "flexible_voxels", "bayer": "RGGB"}})
    with pytest.raises(InputProblem, match=r"Bayer coded_exposure capture is 'fast'.* no 'best'"):
        _colour("RGGB", "best")
    p2c2 = parse_spec({"model": {"system": "p2c2", "bayer": "RGGB", "spatial_factor": 2}})
    odd_sensor = {"measurements": np.ones((1, 3, 4)), "mask": np.ones((2, 6, 8), np.float32)}
    with pytest.raises(InputProblem, match="the sensor's frames 3x4 are not even"):
        engine.reconstruct(p2c2, odd_sensor)
    spec = parse_spec({"model": {"system": "coded_exposure", "bayer": "RGGB"}})
    odd = {"measurements": np.ones((1, 7, 8), np.float32), "mask": np.ones((2, 7, 8), np.float32)}
    with pytest.raises(InputProblem, match="a Bayer mosaic has whole 2x2 cells"):
        engine.reconstruct(spec, odd)


@pytest.mark.parametrize("pattern", sorted(PATTERNS))
def test_a_coarse_sensor_pixel_colours_its_whole_block(pattern: str) -> None:
    fine = colour_of_pixels(pattern, 12, 12, block=3)
    np.testing.assert_array_equal(fine[::3, ::3], colour_of_pixels(pattern, 4, 4))
    np.testing.assert_array_equal(fine, np.kron(colour_of_pixels(pattern, 4, 4), np.ones((3, 3))))
    flat_green = np.where(fine == 1, 0.5, 0.0)[None]
    expected = np.zeros((1, 12, 12, 3))
    expected[..., 1] = 0.5
    np.testing.assert_allclose(block_demosaic(flat_green, pattern, 3), expected)
    # at block 1 the fill is bilinear demosaicking
    mosaic = np.random.default_rng(0).random((1, 8, 8))
    np.testing.assert_allclose(
        block_demosaic(mosaic, pattern, 1)[:, 2:-2, 2:-2],
        bilinear_demosaic(mosaic, pattern)[:, 2:-2, 2:-2],
    )


def _colour_p2c2_gain(seed: int) -> float:
    """Colour p2c2 on a coarse Bayer sensor (s = 2), 48 x 48: dB over per-plane p2c2 + block
    demosaicking."""
    pattern = ORDER[seed % 4]
    video = colour_video(seed, 8, 48, speed=[0.5, 1, 2][seed % 3], direction_deg=40 * seed)
    capture = mosaic_capture(video * 255, pattern, seed, [0.0, 0.01][seed % 2], factor=2)
    spec = parse_spec({"model": {"system": "p2c2", "bayer": pattern, "spatial_factor": 2}})
    result = engine.reconstruct(spec, capture)
    assert result.array.shape == (8, 48, 48, 3)
    assert result.report.model["bayer"] == pattern and len(result.report.model["planes"]) == 4
    truth = capture["ground_truth"]
    return psnr(result.array, truth) - psnr(per_plane_p2c2_baseline(capture, pattern, 2), truth)


def test_colour_p2c2_loses_nothing_to_the_per_plane_pipeline() -> None:
    # the first of the slow test's seeds below: measured +0.33 dB
    assert _colour_p2c2_gain(12) >= 0.0


@slow
def test_colour_p2c2_at_least_matches_the_per_plane_pipeline_and_adds_where_colours_agree() -> None:
    # issue 16 item 6 for p2c2: colour seeds 12-15;
    # measured +0.33, +0.05, +0.03, +1.29 dB over per-plane p2c2 + block demosaicking
    gains = {seed: _colour_p2c2_gain(seed) for seed in range(12, 16)}
    assert min(gains.values()) >= 0.0 and np.mean(list(gains.values())) >= 0.3, gains


def test_a_moving_colour_snapshot_is_not_read_as_still() -> None:
    # colour seeds 20, 22, 27 (moving 2, 1 and 0.5 px a sub-frame) passed the still test when
    # it was taken on the whole mosaic (+0.70, +0.13, +2.97 dB over per-plane GAP-TV); each
    # phase tested alone and pooled, they read as moving: +2.57, +1.32, +3.87
    for seed in (20, 22, 27):
        pattern = ORDER[seed % 4]
        video = colour_video(seed, 8, 64, speed=[0.5, 1, 2][seed % 3], direction_deg=40 * seed)
        capture = mosaic_capture(video * 255, pattern, seed, noise=[0.0, 0.01, 0.02][seed % 3])
        # the colour GAP alone (the figures above are its: the panning candidate adds more)
        result = engine.reconstruct(_colour(pattern, "fast"), capture)
        still = result.report.model["still_scene"]
        assert not still["used"] and len(still["motion_z_by_phase"]) == 4, still["reason"]
        truth = capture["ground_truth"]
        gain = psnr(result.array, truth) - psnr(per_plane_baseline(capture, pattern), truth)
        assert gain >= 1.0, (seed, gain)
