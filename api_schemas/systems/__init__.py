"""One module per sensing system, each holding that system's descriptor (a Strict model whose
`system` field is a one-value Literal): a new system is a new module here, found on import.

SYSTEMS maps every system's name to its descriptor, sorted by name; the engine builds its
solvers from the same names (engine.systems.SOLVE: engine.systems.<name>.solve).
"""

from __future__ import annotations

import importlib
import pkgutil
from typing import get_args

from api_schemas.model_base import Strict

SHARED_MODULES = ("shared",)  # helpers several descriptors use; no system of their own


def _descriptors(module) -> list[type[Strict]]:
    found = []
    for value in vars(module).values():
        if (
            isinstance(value, type)
            and issubclass(value, Strict)
            and value.__module__ == module.__name__
            and "system" in value.model_fields
        ):
            found.append(value)
    return found


def _discover() -> dict[str, type[Strict]]:
    systems: dict[str, type[Strict]] = {}
    for info in pkgutil.iter_modules(__path__):
        if info.name in SHARED_MODULES or info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        descriptors = _descriptors(module)
        if len(descriptors) != 1:
            raise ImportError(
                f"api_schemas.systems.{info.name} must define exactly one descriptor (a model "
                f"with a 'system' field); it defines {len(descriptors)}"
            )
        (model,) = descriptors
        (name,) = get_args(model.model_fields["system"].annotation)
        if name != info.name:
            raise ImportError(
                f"api_schemas.systems.{info.name} describes system {name!r}: a system's "
                "descriptor lives in the module of its name"
            )
        systems[name] = model
    return dict(sorted(systems.items()))


SYSTEMS = _discover()

__all__ = ["SYSTEMS"]
