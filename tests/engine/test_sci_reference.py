"""The published GAP-TV number on the Drop scene, through engine.reconstruct (the bar of the
skeleton issue: the same PSNR within 0.1 dB with the same recipe), and the quality mode."""

import pytest

from bench.sci_data import PUBLISHED_GAPTV, load_scene, protocol_metrics, sci_data_dir
from tests.marks import slow

pytestmark = pytest.mark.skipif(
    not (sci_data_dir() / "drop40_cacti.mat").is_file(),
    reason=f"SCI reference data not found at {sci_data_dir()} (set RECON_SCI_DATA)",
)


@pytest.mark.parametrize("precision", ["float32", "float64"])
def test_drop_first_snapshot_matches_published_gaptv(precision: str) -> None:
    import engine

    scene = load_scene("drop40")
    spec = {
        "model": {"system": "coded_exposure"},
        "recon": {"data_scale": 255.0, "precision": precision, "prior": "tv"},
    }
    result = engine.reconstruct(spec, {"measurements": scene["meas"][0], "mask": scene["mask"]})
    psnr, ssim = protocol_metrics(result.array, scene["orig"][:8])
    published_psnr, published_ssim = PUBLISHED_GAPTV["drop40"]
    assert abs(psnr - published_psnr) < 0.1
    assert abs(ssim - published_ssim) < 0.002


@slow
def test_drop_first_snapshot_quality_mode() -> None:
    import engine

    scene = load_scene("drop40")
    spec = {"model": {"system": "coded_exposure"}, "recon": {"data_scale": 255.0}}
    result = engine.reconstruct(spec, {"measurements": scene["meas"][0], "mask": scene["mask"]})
    psnr, ssim = protocol_metrics(result.array, scene["orig"][:8])
    assert result.report.model["quality_mode"] is True
    # measured 41.33 dB / 0.991 (GAP-TV: 34.95 / 0.966; DeSCI, published: 43.10 / 0.992)
    assert psnr > 40.5
    assert ssim > 0.985


def _crop_capture(name: str, top: int, left: int, size: int = 64) -> tuple[dict, object]:
    """The first snapshot of a scene cut to size x size, its measurement recomputed from orig."""
    import numpy as np

    scene = load_scene(name)
    window = np.s_[:, top : top + size, left : left + size]
    orig, mask = scene["orig"][:8][window], scene["mask"][window]
    meas = np.sum(mask.astype(np.float64) * orig, axis=0)
    return {"measurements": meas, "mask": mask}, orig


# 64x64 crops of the first snapshots, measurements recomputed: quality best - balanced measured
# +2.98 (traffic), +3.04 and +0.56 (runner), +1.27 dB (drop)
CROPS = [("traffic48", 96, 96), ("runner40", 96, 128), ("runner40", 160, 32), ("drop40", 96, 96)]


@slow
def test_best_beats_balanced_on_crops() -> None:
    import engine

    gains = []
    for name, top, left in CROPS:
        capture, orig = _crop_capture(name, top, left)
        psnr = {}
        for quality in ("balanced", "best"):
            spec = {
                "model": {"system": "coded_exposure"},
                "recon": {"data_scale": 255.0, "quality": quality},
            }
            result = engine.reconstruct(spec, capture)
            assert result.report.model["quality"] == quality
            psnr[quality] = protocol_metrics(result.array, orig)[0]
        gains.append(psnr["best"] - psnr["balanced"])
    assert min(gains) > 0.4, gains
    assert sum(gains) / len(gains) > 1.5, gains
