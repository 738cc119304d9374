"""How a lab's file stores each role's array: which array inside a .mat / .npz / .h5 (`key`)
and in which axis order (`axes`, a permutation of the role's canonical letters).

Canonical letters (DESIGN.md): T sub-frame time, K snapshot, H rows, W columns, C colour,
M measurement or pattern index, D depth along the ray, N flattened pixels, F frame. Each
model declares its roles' canonical orders in `role_axes` (one string per accepted rank);
arrays are moved to that order before any shape check, so the rest of the project only ever
sees canonical arrays.
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from api_schemas.errors import InputProblem
from api_schemas.model_base import Strict

LETTERS = "TKHWCMDNF"


class InputLayout(Strict):
    key: Annotated[str, Field(min_length=1, max_length=256)] | None = Field(
        default=None,
        description="The array to read inside a .mat / .npz / .h5 file that holds several "
        "(e.g. 'meas'); null: the array named after the role, or the only one.",
    )
    axes: Annotated[str, Field(pattern=f"^[{LETTERS}]{{1,6}}$")] | None = Field(
        default=None,
        description="The stored axis order, a permutation of the role's canonical letters "
        "(e.g. 'HWK' for measurements stored (H, W, K), as MATLAB files usually are); null: "
        "stored in the canonical order.",
    )


def canonical_order(role_axes: tuple[str, ...], role: str, axes: str) -> str:
    """The canonical order that `axes` is a permutation of; an InputProblem naming the role and
    its letters otherwise."""
    for order in role_axes:
        if sorted(order) == sorted(axes):
            return order
    raise InputProblem(
        f"inputs.{role}.axes {axes!r} is not an order of {role}'s axes; its canonical letters "
        f"are {' or '.join(role_axes)} ({describe(role_axes)}): give each once, in the order "
        "the file stores them.",
        role=role,
    )


def describe(role_axes: tuple[str, ...]) -> str:
    names = {
        "T": "sub-frame time",
        "K": "snapshot",
        "H": "rows",
        "W": "columns",
        "C": "colour",
        "M": "measurement or pattern",
        "D": "depth",
        "N": "flattened pixel",
        "F": "frame",
    }
    letters = dict.fromkeys("".join(role_axes))
    return ", ".join(f"{c} {names[c]}" for c in letters)


def to_canonical(array: np.ndarray, role: str, axes: str, role_axes: tuple[str, ...]) -> np.ndarray:
    """The array as stored with axis order `axes`, moved to the role's canonical order."""
    order = canonical_order(role_axes, role, axes)
    if array.ndim != len(axes):
        raise InputProblem(
            f"inputs.{role}.axes {axes!r} names {len(axes)} axes, but the {role} array has "
            f"{array.ndim} (shape {list(array.shape)}).",
            role=role,
        )
    if axes == order:
        return array
    return np.ascontiguousarray(np.transpose(array, [axes.index(c) for c in order]))
