"""Makers of hostile input files: ones that point outside themselves, lie about their size, or
decompress to far more than they weigh. Shared by the reader tests and the service tests."""

from __future__ import annotations

import struct
import zipfile
import zlib
from pathlib import Path

import h5py
import numpy as np

MAT73_HEADER = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: test HDF5 schema 1.00 ."
BOMB_BYTES = 1 << 29  # zeros inside each bomb: 512 MiB decoded, well under 1 MiB stored


def mat73(path: Path, build) -> Path:
    """An HDF5 file with MATLAB's 512-byte text header, its contents made by build(file)."""
    with h5py.File(path, "w", userblock_size=512) as f:
        build(f)
    with path.open("r+b") as f:
        f.write(MAT73_HEADER)
    return path


def external_storage(path: Path, target: Path, n: int) -> Path:
    return mat73(
        path,
        lambda f: f.create_dataset(
            "measurements", shape=(n, 1, 1), dtype="u1", external=[(str(target), 0, n)]
        ),
    )


def external_link(path: Path, other: Path) -> Path:
    with h5py.File(other, "w") as g:
        g["secret"] = np.arange(16, dtype=np.uint8)

    def build(f):
        f["measurements"] = h5py.ExternalLink(str(other), "/secret")

    return mat73(path, build)


def virtual_dataset(path: Path, other: Path) -> Path:
    with h5py.File(other, "w") as g:
        g["secret"] = np.arange(16, dtype=np.uint8)

    def build(f):
        layout = h5py.VirtualLayout(shape=(16,), dtype="u1")
        layout[:] = h5py.VirtualSource(str(other), "secret", shape=(16,))
        f.create_virtual_dataset("measurements", layout)

    return mat73(path, build)


def soft_link(path: Path, target: str, loop: bool = False) -> Path:
    def build(f):
        f["data"] = np.arange(12, dtype=np.float32).reshape(3, 4)
        if loop:
            f["a"] = h5py.SoftLink("/b")
            f["b"] = h5py.SoftLink("/a")
        f["measurements"] = h5py.SoftLink(target)

    return mat73(path, build)


def npy_header(shape: tuple[int, ...], dtype: str = "<f8") -> bytes:
    header = {"descr": dtype, "fortran_order": False, "shape": shape}
    text = repr(header).encode("latin1")
    pad = 64 - (10 + len(text) + 1) % 64
    text += b" " * pad + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(text)) + text


def lying_npy(path: Path, shape=(10**6, 10**6)) -> Path:
    path.write_bytes(npy_header(shape) + b"\0" * 100)
    return path


def lying_npz(path: Path, shape=(10**6, 10**6)) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("measurements.npy", npy_header(shape) + b"\0" * 100)
    return path


def unwritten_chunked(path: Path) -> Path:
    return mat73(
        path,
        lambda f: f.create_dataset(
            "measurements", shape=(10**6, 10**6), dtype="f8", chunks=(1024, 1024)
        ),
    )


def _zeros(n: int, chunk: int = 1 << 22):
    zero = bytes(chunk)
    for start in range(0, n, chunk):
        yield zero[: min(chunk, n - start)]


def npz_bomb(path: Path, n: int = BOMB_BYTES) -> Path:
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as z:
        with z.open("measurements.npy", "w", force_zip64=True) as member:
            member.write(npy_header((n,), "|u1"))
            for block in _zeros(n):
                member.write(block)
    return path


def hdf5_bomb(path: Path, n: int = BOMB_BYTES) -> Path:
    def build(f):
        ds = f.create_dataset(
            "measurements", shape=(n,), dtype="u1", chunks=(1 << 22,), compression="gzip"
        )
        block = np.zeros(1 << 22, dtype=np.uint8)
        for start in range(0, n, 1 << 22):
            ds[start : start + len(block)] = block

    return mat73(path, build)


def _tag(mdtype: int, body: bytes) -> bytes:
    return struct.pack("<II", mdtype, len(body)) + body + b"\0" * (-len(body) % 8)


def mat5_header() -> bytes:
    text = b"MATLAB 5.0 MAT-file, Platform: test".ljust(116, b" ")
    return text + b"\0" * 8 + struct.pack("<H", 0x0100) + b"IM"


def mat5_bomb(path: Path, n: int = BOMB_BYTES, stored_n: int | None = None) -> Path:
    """A compressed uint8 variable declared (n, 1); its data element holds stored_n zeros."""
    stored_n = n if stored_n is None else stored_n
    head = (
        _tag(6, struct.pack("<II", 9, 0))  # array flags: class uint8
        + _tag(5, struct.pack("<ii", n, 1))  # dims
        + _tag(1, b"measurements")
    )
    data_tag = struct.pack("<II", 2, stored_n)
    padding = -stored_n % 8
    body_len = len(head) + 8 + stored_n + padding
    compressor = zlib.compressobj(9)
    parts = [compressor.compress(struct.pack("<II", 14, body_len) + head + data_tag)]
    for block in _zeros(stored_n + padding):
        parts.append(compressor.compress(block))
    parts.append(compressor.flush())
    compressed = b"".join(parts)
    path.write_bytes(mat5_header() + struct.pack("<II", 15, len(compressed)) + compressed)
    return path
