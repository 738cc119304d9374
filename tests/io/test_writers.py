"""Outputs: float32 .npy and multi-page float TIFF that read back exactly, a preview PNG, no
temporary files left behind."""

from pathlib import Path

import numpy as np

from api_schemas import OutputKind
from recon_io import read_array, write_outputs
from recon_io.writers import tile_frames


def test_outputs_read_back(tmp_path: Path) -> None:
    video = np.random.default_rng(0).random((5, 6, 9)) * 300.0  # float64 in, float32 out
    names = write_outputs(tmp_path, video, list(OutputKind))
    assert sorted(names) == ["preview.gif", "preview.png", "result.npy", "result.tif"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)  # nothing temporary
    npy = np.load(tmp_path / "result.npy")
    assert npy.dtype == np.float32
    np.testing.assert_array_equal(npy, video.astype(np.float32))
    tif = read_array(tmp_path / "result.tif", "result")
    assert tif.dtype == np.float32
    np.testing.assert_array_equal(tif, video.astype(np.float32))
    preview = read_array(tmp_path / "preview.png", "preview")
    assert preview.dtype == np.uint8 and preview.shape == (1, 2 * 6 + 2, 3 * 9 + 4)


def test_a_video_preview_is_also_an_animated_gif_of_every_frame(tmp_path: Path) -> None:
    import OpenImageIO as oiio

    video = np.zeros((6, 10, 12))
    video[np.arange(6), 4, np.arange(6) * 2] = 1.0  # a dot moving right, one frame each
    write_outputs(tmp_path, video, [OutputKind.preview])
    gif = oiio.ImageInput.open(str(tmp_path / "preview.gif"))
    frames, shown = [], None
    while gif.seek_subimage(len(frames), 0):
        rgba = gif.read_image("uint8")  # a later frame holds only the pixels that changed
        shown = (
            rgba[..., :3] if shown is None else np.where(rgba[..., 3:] > 0, rgba[..., :3], shown)
        )
        frames.append(shown)
    gif.close()
    assert len(frames) == 6 and frames[0].shape == (10, 12, 3)
    brightest = [np.unravel_index(np.argmax(f[..., 0]), f.shape[:2]) for f in frames]
    assert brightest == [(4, 2 * t) for t in range(6)]


def test_an_image_or_a_series_gets_no_animation(tmp_path: Path) -> None:
    assert "preview.gif" not in write_outputs(tmp_path / "a", np.ones((8, 9)), [OutputKind.preview])
    assert "preview.gif" not in write_outputs(tmp_path / "b", np.ones(40), [OutputKind.preview])
    assert "preview.gif" not in write_outputs(
        tmp_path / "c", np.ones((1, 8, 9)), [OutputKind.preview]
    )


def test_only_requested_outputs_are_written(tmp_path: Path) -> None:
    write_outputs(tmp_path, np.zeros((2, 3, 3)), [OutputKind.npy])
    assert [p.name for p in tmp_path.iterdir()] == ["result.npy"]


def test_preview_tiles_and_scales() -> None:
    grid = tile_frames(np.stack([np.zeros((4, 4)), np.ones((4, 4))]))
    assert grid.shape == (4, 10)
    assert grid[:, :4].max() == 0 and grid[:, 6:].min() == 255


def test_an_infinite_psnr_is_written_as_strict_json(tmp_path: Path) -> None:
    import json
    import math

    from api_schemas import Report, SolverReport
    from api_schemas.report import Metrics
    from recon_io.writers import write_report

    report = Report(
        system="structured_light",
        result_shape=[2],
        input_shapes={},
        precision="float32",
        model={"weight": math.nan},
        solver=SolverReport(name="ls", iterations=1, stop_reason="exact"),
        residual=0.0,
        timings_s={"solve": 0.1},
        peak_memory_mb=1.0,
        metrics=Metrics(psnr=math.inf, ssim=None, nrmse=0.0, psnr_peak=1.0),
    )
    text = write_report(tmp_path, report).read_text()
    assert "Infinity" not in text and "NaN" not in text

    def refuse(constant: str):
        raise ValueError(constant)

    written = json.loads(text, parse_constant=refuse)  # what a browser's JSON.parse accepts
    assert written["metrics"]["psnr"] is None and written["model"]["weight"] is None
    assert written["metrics"]["nrmse"] == 0.0


def test_a_live_preview_is_a_small_png_of_any_iterate(tmp_path: Path) -> None:
    import OpenImageIO as oiio

    from recon_io.writers import LIVE_PREVIEW_SIDE, preview_png

    tall = preview_png(np.random.default_rng(1).random((5000, 64)))  # per-ray (rays, depth)
    assert tall is not None and tall[:8] == b"\x89PNG\r\n\x1a\n"
    (tmp_path / "live.png").write_bytes(tall)
    spec = oiio.ImageBuf(str(tmp_path / "live.png")).spec()
    assert max(spec.height, spec.width) <= LIVE_PREVIEW_SIDE and spec.height >= 1000
    assert preview_png(np.full((4, 8, 8), np.nan)) is None  # never a picture of NaN
    assert preview_png(np.zeros(0)) is None
