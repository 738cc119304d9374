"""Read one input array from .npy, .npz, .mat (v5 and v7.3) or images through OpenImageIO.

The format is told by the file's first bytes, not its name, because the service stores uploads
under names of its own. Arrays come back as stored (no axis reordering): the contract's order is
time / pattern first. An image stack's pages (TIFF pages, EXR parts) are the first axis.

Every file is hostile until proven otherwise: each reader checks what the file declares (which
array, its dtype and shape) against the element limit before it allocates or decodes anything,
reads only the array the role names, and follows no reference out of the file. Whatever goes
wrong inside a reader becomes one InputProblem sentence that names no server path.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from api_schemas import InputProblem, JobSpec
from api_schemas.layout import to_canonical
from recon_io.declared import DEFAULT_MAX_ELEMENTS, check_declared
from recon_io.hdf5_reader import read_hdf5
from recon_io.mat5_reader import read_mat5
from recon_io.npy_reader import read_npy_stream, read_npz

_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
# signature -> the OpenImageIO plugin that reads it (never let OIIO guess from the bytes)
_IMAGE_SIGNATURES = {
    b"II*\x00": "tiff",
    b"MM\x00*": "tiff",
    b"\x76\x2f\x31\x01": "openexr",
    b"\x89PNG\r\n\x1a\n": "png",
}
_EXTENSIONS = {"tiff": "tif", "openexr": "exr", "png": "png"}
_OIIO_DTYPES = {
    "uint8": np.uint8,
    "uint16": np.uint16,
    "int16": np.int16,
    "uint32": np.uint32,
    "int32": np.int32,
    "half": np.float16,
    "float": np.float32,
    "double": np.float64,
}

__all__ = ["DEFAULT_MAX_ELEMENTS", "read_array", "read_inputs", "sniff_format"]


def sniff_format(head: bytes) -> str | None:
    if head.startswith(b"\x93NUMPY"):
        return "npy"
    if head.startswith(b"PK\x03\x04"):
        return "npz"
    if head[:512].startswith(b"MATLAB 7.3") or head[512:520] == _HDF5_SIGNATURE:
        return "mat73"
    if head.startswith(b"MATLAB 5.0"):
        return "mat5"
    if head.startswith(_HDF5_SIGNATURE):
        return "mat73"
    if any(head.startswith(sig) for sig in _IMAGE_SIGNATURES):
        return "image"
    return None


def _read_npy(path: Path, role: str, max_elements: int) -> np.ndarray:
    with path.open("rb") as f:
        return read_npy_stream(f, path.stat().st_size, role, max_elements, ".npy file")


def _read_image(path: Path, role: str, max_elements: int, head: bytes) -> np.ndarray:
    import OpenImageIO as oiio

    plugin = next(name for sig, name in _IMAGE_SIGNATURES.items() if head.startswith(sig))
    # OIIO picks its plugin by the name's extension, and an upload's name has none: it would
    # then try every plugin it has. Give it a name that says the sniffed format, and check.
    with tempfile.TemporaryDirectory(prefix="recon-image-") as tmp:
        alias = Path(tmp) / f"upload.{_EXTENSIONS[plugin]}"
        alias.symlink_to(path.resolve())
        inp = oiio.ImageInput.open(str(alias))
        if inp is None:
            oiio.geterror()  # clear it: it names the file
            raise InputProblem(f"{role}: the {plugin} image could not be opened.", role=role)
        if inp.format_name() != plugin:
            inp.close()
            raise InputProblem(f"{role}: the file is not a {plugin} image.", role=role)
        return _read_pages(inp, role, max_elements)


def _read_pages(inp, role: str, max_elements: int) -> np.ndarray:
    try:
        pages, specs = [], []
        while len(specs) <= max_elements and inp.seek_subimage(len(specs), 0):
            specs.append(inp.spec())
        first = specs[0]
        declared = sum(s.width * s.height * s.nchannels for s in specs)
        if declared > max_elements:
            raise InputProblem(
                f"{role}: the image declares {len(specs)} page(s) of {first.width}x{first.height}"
                f"x{first.nchannels}, {declared} values, over the limit of {max_elements}; send a "
                "smaller capture or split it into jobs.",
                role=role,
            )
        for i, s in enumerate(specs):
            if (s.width, s.height) != (first.width, first.height):
                raise InputProblem(
                    f"{role}: page {i} is {s.width}x{s.height} but page 0 is "
                    f"{first.width}x{first.height}; every page of a stack must be the same size.",
                    role=role,
                )
            if s.nchannels != 1:
                raise InputProblem(
                    f"{role}: page {i} has {s.nchannels} channels; send single-channel "
                    "(grayscale) images, one page per frame.",
                    role=role,
                )
            inp.seek_subimage(i, 0)
            fmt = str(s.format)
            pixels = inp.read_image(fmt if fmt in _OIIO_DTYPES else "float")
            if pixels is None:
                raise InputProblem(f"{role}: page {i} could not be decoded.", role=role)
            pages.append(np.asarray(pixels).reshape(s.height, s.width))
        return np.stack(pages)
    finally:
        inp.close()


def _scrub(message: str, path: Path) -> str:
    """A library's message without the server's file names in it."""
    for name in (str(path.resolve()), str(path), str(path.parent)):
        message = message.replace(name, "<upload>")
    return message


def read_array(
    path: str | Path, role: str, max_elements: int = DEFAULT_MAX_ELEMENTS, key: str | None = None
) -> np.ndarray:
    """Read the array for `role` (or the one named `key`) from `path`; every failure is one
    InputProblem sentence."""
    path = Path(path)
    with path.open("rb") as f:
        head = f.read(1024)
    fmt = sniff_format(head)
    if fmt is None:
        raise InputProblem(
            f"{role} is not a readable array: send .npy, .npz, .mat (v5 or v7.3), or a TIFF, "
            "EXR or PNG image stack.",
            role=role,
        )
    if key is not None and fmt in ("npy", "image"):
        raise InputProblem(
            f"{role}: a key ({key!r}) names an array inside a .mat, .npz or .h5 file, but this "
            f"file is {fmt}, which holds one array; leave the key out.",
            role=role,
        )
    try:
        if fmt == "npy":
            array = _read_npy(path, role, max_elements)
        elif fmt == "npz":
            array = read_npz(path, role, max_elements, key)
        elif fmt == "mat5":
            array = read_mat5(path, role, max_elements, key)
        elif fmt == "mat73":
            array = read_hdf5(path, role, max_elements, key)
        else:
            array = _read_image(path, role, max_elements, head)
    except InputProblem as exc:
        raise InputProblem(_scrub(exc.detail, path), role=role) from None
    except MemoryError:
        raise InputProblem(
            f"{role} is too large to read on this server; send a smaller capture.", role=role
        ) from None
    except Exception as exc:  # hostile bytes can make any library raise anything
        reason = _scrub(str(exc) or type(exc).__name__, path)
        raise InputProblem(
            f"{role} looks like {fmt} but could not be read ({reason}); check the file is "
            "complete.",
            role=role,
        ) from None
    check_declared(role, array.shape, array.dtype, max_elements, "array")
    return array


def read_inputs(
    spec: JobSpec, paths: dict[str, Path], max_elements: int = DEFAULT_MAX_ELEMENTS
) -> dict[str, np.ndarray]:
    """Every role's array as the spec's `inputs` says it is stored (which key, which axis
    order), moved to the role's canonical order."""
    arrays = {}
    for role, path in paths.items():
        layout = spec.inputs.get(role)
        array = read_array(path, role, max_elements, key=layout.key if layout else None)
        if layout is not None and layout.axes is not None:
            array = to_canonical(array, role, layout.axes, spec.model.role_axes[role])
        arrays[role] = array
    return arrays
