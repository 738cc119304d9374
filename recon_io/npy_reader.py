"""Read .npy data (a file, or a member of an .npz) from its header first, never past it blindly."""

from __future__ import annotations

import zipfile
from typing import BinaryIO

import numpy as np
from numpy.lib import format as npy_format

from api_schemas import InputProblem
from recon_io.declared import check_declared, pick_name

MAX_HEADER_BYTES = 10_000


def read_npy_stream(stream: BinaryIO, size: int, role: str, max_elements: int, what: str):
    """The array in `stream`, whose total length is `size` bytes; the header's declared size is
    checked against the limit and against `size` before anything is allocated."""
    if stream.read(6) != b"\x93NUMPY":
        raise InputProblem(f"{role}: the {what} is not a .npy array (no NumPy header).", role=role)
    major, minor = stream.read(2)
    if (major, minor) == (1, 0):
        header = npy_format.read_array_header_1_0(stream, max_header_size=MAX_HEADER_BYTES)
    elif (major, minor) in ((2, 0), (3, 0)):
        header = npy_format.read_array_header_2_0(stream, max_header_size=MAX_HEADER_BYTES)
    else:
        raise InputProblem(
            f"{role}: the {what} has an unknown .npy version {major}.{minor}.", role=role
        )
    shape, fortran_order, dtype = header
    nbytes = check_declared(role, tuple(shape), dtype, max_elements, what)
    available = size - stream.tell()
    if available != nbytes:
        raise InputProblem(
            f"{role}: the {what} declares shape {list(shape)} of {dtype} ({nbytes} bytes) but "
            f"holds {available} bytes of data; send the complete file.",
            role=role,
        )
    data = bytearray(nbytes)
    view = memoryview(data)
    filled = 0
    while filled < nbytes:
        got = stream.readinto(view[filled:])
        if not got:
            raise InputProblem(f"{role}: the {what} ends before its data does.", role=role)
        filled += got
    array = np.frombuffer(data, dtype=dtype)
    return array.reshape(shape, order="F" if fortran_order else "C")


def read_npz(path, role: str, max_elements: int, key: str | None = None) -> np.ndarray:
    """Only the role's member is read, and only after its own header was checked."""
    with zipfile.ZipFile(path) as archive:
        members = {
            info.filename.removesuffix(".npy"): info
            for info in archive.infolist()
            if not info.is_dir()
        }
        name = pick_name(members, role, ".npz archive", key)
        info = members[name]
        if info.flag_bits & 0x1:
            raise InputProblem(f"{role}: the .npz member {name!r} is encrypted.", role=role)
        with archive.open(info) as stream:
            return read_npy_stream(
                stream, info.file_size, role, max_elements, f".npz member {name!r}"
            )
