"""Read one input array from .npy, .npz, .mat (v5 and v7.3) or images through OpenImageIO.

The format is told by the file's first bytes, not its name, because the service stores uploads
under names of its own. Arrays come back as stored (no axis reordering): the contract's order is
time / pattern first. An image stack's pages (TIFF pages, EXR parts) are the first axis.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from api_schemas import InputProblem

# Refuse images whose header declares more elements than this before decoding any pixel.
DEFAULT_MAX_ELEMENTS = 1 << 28

_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
_IMAGE_SIGNATURES = (b"II*\x00", b"MM\x00*", b"\x76\x2f\x31\x01", b"\x89PNG\r\n\x1a\n")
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


def _pick(named: dict[str, np.ndarray], role: str, what: str) -> np.ndarray:
    if role in named:
        return named[role]
    if len(named) == 1:
        return next(iter(named.values()))
    raise InputProblem(
        f"{role}: the {what} holds {len(named)} arrays ({', '.join(sorted(named)) or 'none'}); "
        f"name the one to use {role!r} or send a file with a single array.",
        role=role,
    )


def _read_npz(path: Path, role: str) -> np.ndarray:
    with np.load(path, allow_pickle=False) as z:
        return _pick({k: z[k] for k in z.files}, role, ".npz archive")


def _read_mat5(path: Path, role: str) -> np.ndarray:
    from scipy.io import loadmat

    variables = {k: v for k, v in loadmat(path).items() if not k.startswith("__")}
    variables = {
        k: v for k, v in variables.items() if isinstance(v, np.ndarray) and v.dtype != object
    }
    return _pick(variables, role, ".mat file")


def _read_mat73(path: Path, role: str) -> np.ndarray:
    import h5py

    with h5py.File(path, "r") as f:
        names = {k: f[k] for k in f if isinstance(f[k], h5py.Dataset) and not k.startswith("#")}
        data = _pick(names, role, ".mat (v7.3) file")[()]
    # MATLAB writes column-major; h5py shows the axes reversed. Undo it so v7.3 and v5 agree.
    return np.ascontiguousarray(np.transpose(data))


def _read_image(path: Path, role: str, max_elements: int) -> np.ndarray:
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise InputProblem(f"{role}: the image could not be opened ({oiio.geterror()}).", role=role)
    try:
        pages, specs = [], []
        while inp.seek_subimage(len(specs), 0):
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


def read_array(path: str | Path, role: str, max_elements: int = DEFAULT_MAX_ELEMENTS) -> np.ndarray:
    """Read the array for `role` from `path`; every failure is one InputProblem sentence."""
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
    try:
        if fmt == "npy":
            array = np.load(path, allow_pickle=False)
        elif fmt == "npz":
            array = _read_npz(path, role)
        elif fmt == "mat5":
            array = _read_mat5(path, role)
        elif fmt == "mat73":
            array = _read_mat73(path, role)
        else:
            array = _read_image(path, role, max_elements)
    except InputProblem:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, KeyError, IndexError) as exc:
        raise InputProblem(
            f"{role} looks like {fmt} but could not be read ({exc}); check the file is complete.",
            role=role,
        ) from exc
    if array.size > max_elements:
        raise InputProblem(
            f"{role} has {array.size} values, over the limit of {max_elements}.", role=role
        )
    return array
