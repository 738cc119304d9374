"""One module per sensing system, named as the system: descriptor + arrays -> plan -> solve.

SOLVE is built from the contract's list of systems (api_schemas.systems.SYSTEMS), so the two
cannot disagree: a system with a descriptor and no engine module fails at import, naming it.
"""

import importlib

from api_schemas.systems import SYSTEMS
from engine.systems.common import SystemOutcome


def _solver(name: str):
    try:
        module = importlib.import_module(f"engine.systems.{name}")
    except ModuleNotFoundError as exc:
        if exc.name != f"engine.systems.{name}":
            raise
        raise ImportError(
            f"system {name!r} has a descriptor (api_schemas.systems.{name}) but no engine "
            f"module engine/systems/{name}.py with a solve()"
        ) from None
    return module.solve


SOLVE = {name: _solver(name) for name in SYSTEMS}

__all__ = ["SOLVE", "SystemOutcome"]
