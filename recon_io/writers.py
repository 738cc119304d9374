"""Write a job's outputs: result.npy, result.tif, preview.png (and preview.gif for a video),
report.json.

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
ANIMATED_PREVIEW = "preview.gif"  # beside preview.png when the result has several frames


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
    _write_subimages(path, oiio.ImageSpec(width, height, channels, fmt), pages)


def _write_subimages(path: Path, spec, pages: np.ndarray, declare_all: bool = True) -> None:
    """Each page a subimage of one file. declare_all: the format is told every subimage up
    front (TIFF); else it is created with the first and appended to (GIF's writer needs that)."""
    import OpenImageIO as oiio

    out = oiio.ImageOutput.create(str(path))
    if out is None:
        raise OSError(f"OpenImageIO cannot write {path.suffix}: {oiio.geterror()}")
    if not out.open(str(path), [spec] * len(pages) if declare_all else spec):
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


def _preview_picture(array: np.ndarray) -> np.ndarray | None:
    """What preview.png shows of an array: a plot of a 1-D series, an image, tiled frames, tiled
    colour frames (..., H, W, 3); None for what is not a picture (an empty array)."""
    array = np.real(np.asarray(array))
    if array.size == 0 or not np.all(np.isfinite(array)):
        return None
    if array.ndim == 1:
        return plot_series(array)
    if array.ndim >= 4 and array.shape[-1] == 3:
        return tile_frames(array, colour=True)
    return tile_frames(array)


LIVE_PREVIEW_SIDE = 1024


def preview_png(array: np.ndarray) -> bytes | None:
    """The PNG bytes of an array's preview (a running solve's iterate), None if not a picture;
    every LIVE_PREVIEW_SIDE-th pixel at most on each side, so a preview stays small."""
    picture = _preview_picture(array)
    if picture is None:
        return None
    step = math.ceil(max(picture.shape[:2]) / LIVE_PREVIEW_SIDE)
    picture = np.ascontiguousarray(picture[::step, ::step])
    with tempfile.TemporaryDirectory(prefix="recon-preview-") as tmp:
        path = Path(tmp) / "live.png"
        channels = 3 if picture.ndim == 3 else 1
        _write_image_stack(path, picture[None], "uint8", channels)
        return path.read_bytes()


def animation_frames(array: np.ndarray, colour: bool = False, max_frames: int = 64) -> np.ndarray:
    """A video (T, H, W) or (T, H, W, 3) as uint8 RGB frames (T, H, W, 3) under one scaling,
    at most max_frames of them evenly spaced; frames of a volume are its first-axis slices."""
    frame_shape = array.shape[-3:] if colour else array.shape[-2:]
    frames = array.reshape(-1, *frame_shape)
    if len(frames) > max_frames:
        frames = frames[np.linspace(0, len(frames) - 1, max_frames).round().astype(int)]
    lo, hi = _range(frames)
    scaled = np.clip((frames.astype(np.float64) - lo) / (hi - lo if hi > lo else 1.0), 0, 1)
    scaled = (scaled * 255).round().astype(np.uint8)
    return scaled if colour else np.repeat(scaled[..., None], 3, axis=-1)


def _write_gif(path: Path, frames: np.ndarray, fps: int = 8) -> None:
    """An animated GIF (GIF holds RGB only; each frame appended as a subimage)."""
    import OpenImageIO as oiio

    height, width = frames.shape[1:3]
    spec = oiio.ImageSpec(width, height, 3, "uint8")
    spec.attribute("FramesPerSecond", oiio.TypeRational, (fps, 1))
    _write_subimages(path, spec, frames, declare_all=False)


def is_video(array: np.ndarray, colour: bool = False) -> bool:
    """Several frames of at least 2 x 2 pixels: worth an animated preview."""
    shape = array.shape[:-1] if colour else array.shape
    return len(shape) >= 3 and int(np.prod(shape[:-2])) >= 2 and min(shape[-2:]) >= 2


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


def finite_json(value):
    """The value with every non-finite float as None: JSON has no Infinity or NaN, and strict
    parsers (a browser's JSON.parse, jq) refuse them. An infinite PSNR (a result equal to its
    ground truth) is written as null."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite_json(v) for v in value]
    return value


def write_report(out_dir: Path, report: Report) -> Path:
    path = Path(out_dir) / REPORT_FILE
    text = json.dumps(finite_json(report.model_dump(mode="json")), indent=2, allow_nan=False)
    _atomic(path, lambda p: p.write_text(text))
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
    if OutputKind.preview in outputs and is_video(array, colour):
        frames = animation_frames(array, colour)
        _atomic(out_dir / ANIMATED_PREVIEW, lambda p: _write_gif(p, frames))
        names.append(ANIMATED_PREVIEW)
    return names
