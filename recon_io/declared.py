"""Checks on what a file declares (names, shape, dtype), made before any of its data is read."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from api_schemas import InputProblem

# Refuse arrays whose header declares more elements than this before decoding any value.
DEFAULT_MAX_ELEMENTS = 1 << 28


def pick_name(names: Iterable[str], role: str, what: str, key: str | None = None) -> str:
    """The array to read: the one named `key`, else the one named after the role, else the only
    one."""
    names = sorted(names)
    if key is not None:
        if key in names:
            return key
        raise InputProblem(
            f"{role}: the {what} has no array {key!r}; it holds {', '.join(names) or 'none'}.",
            role=role,
        )
    if role in names:
        return role
    if len(names) == 1:
        return names[0]
    raise InputProblem(
        f"{role}: the {what} holds {len(names)} arrays ({', '.join(names) or 'none'}); "
        f"name the one to use as {role} with the spec's inputs.{role}.key (recon run / submit: "
        f"--input {role}=PATH:KEY) or send a file with a single array.",
        role=role,
    )


def check_declared(
    role: str, shape: tuple[int, ...], dtype: np.dtype, max_elements: int, what: str
) -> int:
    """Refuse a declared array that is not plain real numbers or is over the element limit;
    the number of bytes its data takes."""
    if dtype.kind not in "biuf" or dtype.fields is not None or dtype.subdtype is not None:
        raise InputProblem(
            f"{role}: the {what} declares dtype {dtype}, which is not a real number type; send "
            "integers or floats (8/16-bit, float16/32/64).",
            role=role,
        )
    if any(n < 0 for n in shape):
        raise InputProblem(f"{role}: the {what} declares a negative size {list(shape)}.", role=role)
    count = math.prod(shape)
    if count > max_elements:
        raise InputProblem(
            f"{role}: the {what} declares shape {list(shape)}, {count} values, over the limit of "
            f"{max_elements}; send a smaller capture or split it into jobs.",
            role=role,
        )
    return count * dtype.itemsize
