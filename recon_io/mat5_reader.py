"""Read one numeric array from a MATLAB v5 .mat file, with every size checked before it is used.

A small parser of our own rather than scipy's loadmat: loadmat decodes every variable (and a
compressed one whole) before we could look at its declared size, so a 0.5 MB upload could make
the server decompress gigabytes. Here the file's elements are walked by their tags; a compressed
element is inflated only as far as its header until it is the one the role names, and then only
up to the size its dimensions allow.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass

import numpy as np

from api_schemas import InputProblem
from recon_io.declared import check_declared, pick_name

MI_MATRIX, MI_COMPRESSED = 14, 15
# storage types of numeric data (MAT-file format, "MAT-File Data Types")
MI_DTYPES = dict(
    zip((1, 2, 3, 4, 5, 6, 7, 9, 12, 13), "i1 u1 i2 u2 i4 u4 f4 f8 i8 u8".split(), strict=True)
)
# numeric array classes and the dtype MATLAB means by each
MX_DTYPES = dict(zip(range(6, 16), "f8 f4 i1 u1 i2 u2 i4 u4 i8 u8".split(), strict=True))
MX_NAMES = {1: "cell array", 2: "struct", 3: "object", 4: "char array", 5: "sparse matrix"}
COMPLEX_FLAG, LOGICAL_FLAG = 0x0800, 0x0200
HEADER_PREFIX = 1 << 16  # bytes of a variable inflated to read its name, class and dimensions


@dataclass(frozen=True)
class Variable:
    name: str
    offset: int  # of its element's data in the file
    nbytes: int  # of that data, as stored (compressed or not)
    compressed: bool


class _Elements:
    """Tagged data elements in a byte string, as MAT v5 lays them out (8-byte aligned)."""

    def __init__(self, data: bytes, order: str) -> None:
        self.data, self.order, self.pos = data, order, 0

    def next(self) -> tuple[int, bytes]:
        if self.pos + 8 > len(self.data):
            raise InputProblem("the .mat file ends inside a variable's header.")
        (word,) = struct.unpack_from(self.order + "I", self.data, self.pos)
        if word >> 16:  # small element: type and size in one word, data in the next four bytes
            mdtype, size = word & 0xFFFF, word >> 16
            if size > 4:
                raise InputProblem("the .mat file has a malformed small data element.")
            body = self.data[self.pos + 4 : self.pos + 4 + size]
            self.pos += 8
            return mdtype, body
        mdtype, size = struct.unpack_from(self.order + "II", self.data, self.pos)
        start = self.pos + 8
        if start + size > len(self.data):
            raise EOFError
        self.pos = start + size + (-size % 8)
        return mdtype, self.data[start : start + size]


def _inflate(compressed: bytes, limit: int) -> bytes:
    try:
        return zlib.decompressobj().decompress(compressed, limit)
    except zlib.error as exc:
        raise InputProblem(f"a compressed .mat variable is corrupt ({exc}).") from None


def _variables(data: bytes, order: str) -> list[Variable]:
    found, pos = [], 128
    while pos + 8 <= len(data):
        mdtype, size = struct.unpack_from(order + "II", data, pos)
        if pos + 8 + size > len(data):
            raise InputProblem("the .mat file ends inside a variable; send the complete file.")
        if mdtype in (MI_MATRIX, MI_COMPRESSED):
            body = data[pos + 8 : pos + 8 + size]
            compressed = mdtype == MI_COMPRESSED
            head = _inflate(body, HEADER_PREFIX) if compressed else body[:HEADER_PREFIX]
            found.append(Variable(_header(head, order, compressed)[0], pos + 8, size, compressed))
        pos += 8 + size + (-size % 8 if mdtype != MI_COMPRESSED else 0)
    return found


def _header(element: bytes, order: str, compressed: bool):
    """(name, class, flags, dims, elements positioned at the real part) of a miMATRIX element."""
    if compressed:
        if len(element) < 8 or struct.unpack_from(order + "I", element)[0] != MI_MATRIX:
            raise InputProblem("a compressed .mat variable does not hold a matrix.")
        element = element[8:]
    reader = _Elements(element, order)
    try:
        _, flags = reader.next()
        _, dims_raw = reader.next()
        _, name_raw = reader.next()
    except EOFError:
        raise InputProblem("a .mat variable's header is malformed or too large.") from None
    if len(flags) < 8 or len(dims_raw) < 8 or len(dims_raw) % 4:
        raise InputProblem("a .mat variable's header is malformed.")
    (word,) = struct.unpack_from(order + "I", flags)
    dims = struct.unpack(order + f"{len(dims_raw) // 4}i", dims_raw)
    return name_raw.decode("latin1"), word & 0xFF, word, dims, reader


def read_mat5(path, role: str, max_elements: int, key: str | None = None) -> np.ndarray:
    data = path.read_bytes()
    if len(data) < 128:
        raise InputProblem(f"{role}: the .mat file is shorter than its 128-byte header.", role=role)
    order = {b"IM": "<", b"MI": ">"}.get(data[126:128])
    if order is None:
        raise InputProblem(f"{role}: the .mat file's header has no byte-order mark.", role=role)
    try:
        variables = {v.name: v for v in _variables(data, order)}
        var = variables[pick_name(variables, role, ".mat file", key)]
        return _read_variable(data, var, order, role, max_elements)
    except InputProblem as exc:
        if exc.role is None:
            raise InputProblem(f"{role}: {exc.detail}", role=role) from None
        raise


def _read_variable(data: bytes, var: Variable, order: str, role: str, max_elements: int):
    raw = data[var.offset : var.offset + var.nbytes]
    element = _inflate(raw, HEADER_PREFIX) if var.compressed else raw
    name, mclass, flags, dims, _ = _header(element, order, var.compressed)
    what = f".mat variable {name!r}"
    if mclass not in MX_DTYPES:
        kind = MX_NAMES.get(mclass, f"class {mclass}")
        raise InputProblem(f"{role}: the {what} is a {kind}, not a numeric array.", role=role)
    if flags & COMPLEX_FLAG:
        raise InputProblem(f"{role}: the {what} is complex; send real values.", role=role)
    dtype = np.dtype(bool if flags & LOGICAL_FLAG else order + MX_DTYPES[mclass])
    count = check_declared(role, dims, dtype, max_elements, what) // dtype.itemsize
    if var.compressed:  # now inflate the whole element, but never past what its dims allow
        limit = HEADER_PREFIX + 8 * count + 64
        element = _inflate(raw, limit)
    _, _, _, _, reader = _header(element, order, var.compressed)
    try:
        mdtype, body = reader.next()
    except EOFError:
        raise InputProblem(f"{role}: the {what} ends before its data does.", role=role) from None
    if mdtype not in MI_DTYPES:
        raise InputProblem(f"{role}: the {what} stores its data as type {mdtype}.", role=role)
    stored = np.dtype(order + MI_DTYPES[mdtype])
    if len(body) != count * stored.itemsize:
        raise InputProblem(
            f"{role}: the {what} declares {list(dims)} ({count} values) but stores "
            f"{len(body) // stored.itemsize}.",
            role=role,
        )
    # as scipy's loadmat does: the values in the type they were stored in (MATLAB stores a
    # double array of small integers as uint8), logical arrays as bool
    target = np.dtype(bool) if dtype.kind == "b" else stored.newbyteorder("=")
    values = np.frombuffer(body, dtype=stored).astype(target)
    return values.reshape(dims, order="F") if math.prod(dims) else values.reshape(dims)
