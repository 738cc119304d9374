"""engine.live: a running reconstruction shows its iterate between chunks and finishes early on
request with the iterate it has reached."""

import numpy as np
import pytest

import engine
from engine.live import live
from scenes import simulate_coded_exposure

SPEC = {"model": {"system": "coded_exposure"}, "recon": {"data_scale": 255.0, "prior": "tv"}}


@pytest.fixture(scope="module")
def capture() -> dict[str, np.ndarray]:
    return simulate_coded_exposure(snapshots=1, frames_per_snapshot=8, height=32, width=32, seed=3)


def test_the_observer_sees_every_chunk_iterate_and_the_residuals_so_far(capture) -> None:
    seen: list[tuple[tuple[int, ...], int]] = []
    with live(observe=lambda iterate, residuals: seen.append((iterate().shape, len(residuals)))):
        result = engine.reconstruct(SPEC, capture)
    assert not result.report.finished_early
    # GAP-TV's 40 iterations run in chunks of 10: four looks, each at a (T, H, W) iterate
    assert [n for _, n in seen] == [10, 20, 30, 40]
    assert all(shape == (8, 32, 32) for shape, _ in seen)


def test_a_finish_stops_at_the_next_chunk_and_says_so(capture) -> None:
    looks = []
    with live(observe=lambda it, res: looks.append(len(res)), finish_requested=lambda: bool(looks)):
        early = engine.reconstruct(SPEC, capture)
    report = early.report
    assert report.finished_early
    assert report.solver.iterations == 10 and "finished early" in report.solver.stop_reason
    assert any("finished early on request" in w for w in report.warnings)
    assert np.all(np.isfinite(early.array)) and early.array.shape == (8, 32, 32)
    # the iterate reached after 10 iterations, not a zero or a back-projection
    full = engine.reconstruct(SPEC, capture)
    truth = capture["ground_truth"]
    assert report.metrics.psnr > full.report.metrics.psnr - 6.0
    assert not np.allclose(early.array, full.array)
    assert np.linalg.norm(early.array - truth) < np.linalg.norm(truth)


def test_a_finish_during_the_nonlocal_rounds_skips_the_rest(capture) -> None:
    spec = {**SPEC, "recon": {"data_scale": 255.0, "quality": "balanced"}}
    asked = []

    def finish_after_gap_tv() -> bool:
        return len(asked) > 4  # after GAP-TV's four chunks, at the first non-local round

    with live(observe=lambda it, res: asked.append(1), finish_requested=finish_after_gap_tv):
        result = engine.reconstruct(spec, capture)
    assert result.report.finished_early
    assert result.report.model["nonlocal"]["rounds"] == 1  # of balanced's 5


def test_without_hooks_nothing_is_finished_early(capture) -> None:
    assert not engine.reconstruct(SPEC, capture).report.finished_early
