"""Checks on input arrays that need only numpy, so the service can refuse bad input before it
queues anything and the engine can refuse it when called directly, with the same sentences."""

from __future__ import annotations

import math

import numpy as np

from api_schemas.errors import InputProblem
from api_schemas.spec import JobSpec


def first_bad_index(a: np.ndarray) -> tuple[int, ...] | None:
    bad = ~np.isfinite(a)
    if not bad.any():
        return None
    return tuple(int(i) for i in np.unravel_index(int(np.argmax(bad)), a.shape))


def check_array(role: str, a: np.ndarray) -> None:
    """Refuse dtypes we cannot treat as real intensities, and any NaN/Inf, naming the place."""
    if a.dtype.kind not in "biuf":
        raise InputProblem(
            f"{role} has dtype {a.dtype}, which is not a real number type; send integers or "
            "floats (8/16-bit, float16/32/64).",
            role=role,
        )
    if a.size == 0:
        raise InputProblem(f"{role} is empty (shape {list(a.shape)}).", role=role)
    if a.dtype.kind == "f":
        index = first_bad_index(a)
        if index is not None:
            raise InputProblem(
                f"{role} contains {a[index]} at index {list(index)}; every value must be finite. "
                "Replace NaN/Inf (saturated or dead pixels) before submitting.",
                role=role,
            )


def check_known_roles(spec: JobSpec, roles: list[str]) -> None:
    known = spec.all_roles()
    for role in roles:
        if role not in known:
            raise InputProblem(
                f"unknown input role {role!r} for system {spec.system!r}; its roles are: "
                + ", ".join(known)
                + ".",
                role=role,
            )


def check_role_names(spec: JobSpec, roles: list[str]) -> None:
    check_known_roles(spec, roles)
    for role in spec.model.required_roles:
        if role not in roles:
            raise InputProblem(
                f"input role {role!r} is missing; system {spec.system!r} needs "
                + " and ".join(repr(r) for r in spec.model.required_roles)
                + ".",
                role=role,
            )


def check_inputs(spec: JobSpec, inputs: dict[str, np.ndarray]) -> tuple[int, ...]:
    """Roles present and known, arrays real and finite, shapes consistent; the result's shape."""
    check_role_names(spec, list(inputs))
    for role, array in inputs.items():
        check_array(role, array)
    try:
        shape = spec.model.result_shape({r: tuple(a.shape) for r, a in inputs.items()})
    except InputProblem as exc:
        raise _with_axes_hint(spec, exc, list(inputs)) from None
    check_values = getattr(spec.model, "check_values", None)
    if check_values is not None:  # checks on the values themselves (a binary code, ...)
        check_values(inputs)
    return shape


def check_result_size(shape: tuple[int, ...], max_elements: int) -> None:
    """Refuse, before anything is queued, a job whose result alone would be over the limit
    (model parameters such as image_shape or frame_shape can ask for one)."""
    count = math.prod(shape)
    if count > max_elements:
        raise InputProblem(
            f"the result would be {list(shape)}, {count} values, over the limit of "
            f"{max_elements}; ask for a smaller image, volume or video."
        )


def _with_axes_hint(spec: JobSpec, exc: InputProblem, roles: list[str]) -> InputProblem:
    """A shape that does not fit may be one stored in another axis order (a MATLAB file's
    (H, W, T)): say how to tell us, for every role sent whose order the spec did not name."""
    unnamed = [
        r
        for r in roles
        if r in spec.model.role_axes and (spec.inputs.get(r) is None or not spec.inputs[r].axes)
    ]
    if exc.role is None or not unnamed:  # not a role's shape at fault
        return exc
    orders = ", ".join(f"{r} {' or '.join(spec.model.role_axes[r])}" for r in unnamed)
    return InputProblem(
        f"{exc.detail} If a file stores its array in another axis order, name that order with "
        f"the spec's inputs.ROLE.axes (recon run / submit: --axes ROLE=LETTERS); canonical: "
        f"{orders}.",
        role=exc.role,
    )
