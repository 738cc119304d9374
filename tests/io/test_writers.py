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
    assert sorted(names) == ["preview.png", "result.npy", "result.tif"]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)  # nothing temporary
    npy = np.load(tmp_path / "result.npy")
    assert npy.dtype == np.float32
    np.testing.assert_array_equal(npy, video.astype(np.float32))
    tif = read_array(tmp_path / "result.tif", "result")
    assert tif.dtype == np.float32
    np.testing.assert_array_equal(tif, video.astype(np.float32))
    preview = read_array(tmp_path / "preview.png", "preview")
    assert preview.dtype == np.uint8 and preview.shape == (1, 2 * 6 + 2, 3 * 9 + 4)


def test_only_requested_outputs_are_written(tmp_path: Path) -> None:
    write_outputs(tmp_path, np.zeros((2, 3, 3)), [OutputKind.npy])
    assert [p.name for p in tmp_path.iterdir()] == ["result.npy"]


def test_preview_tiles_and_scales() -> None:
    grid = tile_frames(np.stack([np.zeros((4, 4)), np.ones((4, 4))]))
    assert grid.shape == (4, 10)
    assert grid[:, :4].max() == 0 and grid[:, 6:].min() == 255
