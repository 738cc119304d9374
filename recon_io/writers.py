"""Write a job's outputs: result.npy, result.tif, preview.png, report.json.

Every file is written under a temporary name in the same folder and renamed into place, so a
retried or killed job never leaves half a file under an output's name.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np

from api_schemas import OutputKind, Report

OUTPUT_FILES = {
    OutputKind.npy: "result.npy",
    OutputKind.tiff: "result.tif",
    OutputKind.preview: "preview.png",
}
REPORT_FILE = "report.json"


def _atomic(path: Path, write: Callable[[Path], None]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _write_npy(path: Path, array: np.ndarray) -> None:
    with path.open("wb") as f:
        np.save(f, array.astype(np.float32))


def _write_image_stack(path: Path, pages: np.ndarray, fmt: str, channels: int = 1) -> None:
    """Pages of one channel (..., H, W), or of `channels` (..., H, W, C)."""
    import OpenImageIO as oiio

    if pages.ndim == 1:  # a time series (a photodiode's): one page, one row
        pages = pages[None]
    if channels == 1:
        pages = pages.reshape(-1, *pages.shape[-2:], 1)
    else:
        pages = pages.reshape(-1, *pages.shape[-3:])
    height, width = pages.shape[1:3]
    spec = oiio.ImageSpec(width, height, channels, fmt)
    out = oiio.ImageOutput.create(str(path))
    if out is None:
        raise OSError(f"OpenImageIO cannot write {path.suffix}: {oiio.geterror()}")
    if not out.open(str(path), [spec] * len(pages)):
        raise OSError(out.geterror())
    for i, page in enumerate(pages):
        if i > 0 and not out.open(str(path), spec, "AppendSubimage"):
            raise OSError(out.geterror())
        if not out.write_image(np.ascontiguousarray(page)):
            raise OSError(out.geterror())
    out.close()


def _write_tiff(path: Path, array: np.ndarray, colour: bool = False) -> None:
    _write_image_stack(path, array.astype(np.float32), "float", 3 if colour else 1)


def tile_frames(array: np.ndarray, max_frames: int = 16, colour: bool = False) -> np.ndarray:
    """Frames side by side in a near-square grid, scaled to 0..255 by the 0.5/99.5 percentiles
    (colour: (..., H, W, 3) frames, one scaling for all three channels)."""
    if colour:
        scale = _range(array)
        return np.stack([_tile(array[..., c], max_frames, scale) for c in range(3)], axis=-1)
    return _tile(array, max_frames, _range(array))


def _range(array: np.ndarray) -> tuple[float, float]:
    lo, hi = np.percentile(array.astype(np.float64), [0.5, 99.5])
    return float(lo), float(hi)


def _tile(array: np.ndarray, max_frames: int, scale: tuple[float, float]) -> np.ndarray:
    frames = array.reshape(-1, *array.shape[-2:]).astype(np.float64)
    if len(frames) > max_frames:
        frames = frames[np.linspace(0, len(frames) - 1, max_frames).round().astype(int)]
    lo, hi = scale
    scaled = np.clip((frames - lo) / (hi - lo if hi > lo else 1.0), 0, 1)
    cols = math.ceil(math.sqrt(len(frames)))
    rows = math.ceil(len(frames) / cols)
    h, w = frames.shape[1:]
    grid = np.zeros((rows * h + (rows - 1) * 2, cols * w + (cols - 1) * 2))
    for i, frame in enumerate(scaled):
        r, c = divmod(i, cols)
        grid[r * (h + 2) : r * (h + 2) + h, c * (w + 2) : c * (w + 2) + w] = frame
    return (grid * 255).round().astype(np.uint8)


def plot_series(series: np.ndarray, height: int = 240, width: int = 640) -> np.ndarray:
    """A 1-D result as a line plot: dark line on white, inside a frame, 0.5/99.5 percentiles
    to the frame's bottom and top."""
    from skimage.draw import line_aa

    series = np.asarray(series, dtype=np.float64).ravel()
    canvas = np.ones((height, width))
    margin = 12
    canvas[margin, margin:-margin] = canvas[-margin - 1, margin:-margin] = 0.6
    canvas[margin:-margin, margin] = canvas[margin:-margin, -margin - 1] = 0.6
    lo, hi = np.percentile(series, [0.5, 99.5])
    scaled = np.clip((series - lo) / (hi - lo if hi > lo else 1.0), 0, 1)
    inner_h, inner_w = height - 2 * margin - 3, width - 2 * margin - 3
    xs = margin + 1 + np.round(np.linspace(0, inner_w, len(series))).astype(int)
    ys = margin + 1 + np.round((1 - scaled) * inner_h).astype(int)
    if len(series) == 1:
        canvas[ys[0] - 1 : ys[0] + 2, xs[0] - 1 : xs[0] + 2] = 0
    for i in range(len(series) - 1):
        rr, cc, value = line_aa(ys[i], xs[i], ys[i + 1], xs[i + 1])
        canvas[rr, cc] = np.minimum(canvas[rr, cc], 1 - value)
    return (canvas * 255).round().astype(np.uint8)


def _write_preview(path: Path, array: np.ndarray, colour: bool = False) -> None:
    if colour:
        _write_image_stack(path, tile_frames(array, colour=True)[None], "uint8", 3)
        return
    picture = plot_series(array) if array.ndim == 1 else tile_frames(array)
    _write_image_stack(path, picture[None], "uint8")


def write_extras(out_dir: str | Path, extras: dict[str, np.ndarray]) -> list[str]:
    """A system's further arrays (interpretations, maps), each as <name>.npy, as stored."""
    names = []
    for name, array in extras.items():
        file_name = f"{name}.npy"

        def save(p: Path, a=array) -> None:
            with p.open("wb") as f:
                np.save(f, a.astype(np.float32) if a.dtype.kind == "f" else a)

        _atomic(Path(out_dir) / file_name, save)
        names.append(file_name)
    return names


def write_report(out_dir: Path, report: Report) -> Path:
    path = Path(out_dir) / REPORT_FILE
    _atomic(path, lambda p: p.write_text(json.dumps(report.model_dump(mode="json"), indent=2)))
    return path


def write_outputs(
    out_dir: str | Path, array: np.ndarray, outputs: Iterable[OutputKind], colour: bool = False
) -> list[str]:
    """Write the requested array outputs; report.json is written separately, last. colour: the
    array is (..., H, W, 3) linear RGB (RGB TIFF pages, a colour preview)."""
    out_dir = Path(out_dir)
    writers = {
        OutputKind.npy: _write_npy,
        OutputKind.tiff: lambda p, a: _write_tiff(p, a, colour),
        OutputKind.preview: lambda p, a: _write_preview(p, a, colour),
    }
    names = []
    for kind in dict.fromkeys(outputs):
        name = OUTPUT_FILES[kind]
        _atomic(out_dir / name, lambda p, k=kind: writers[k](p, array))
        names.append(name)
    return names
