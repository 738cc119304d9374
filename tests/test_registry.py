"""One list of systems: the contract's descriptors (api_schemas.systems, one module each) and
the engine's solvers (engine.systems.<name>.solve) are built from it and agree."""

from __future__ import annotations

import pkgutil
from pathlib import Path
from typing import get_args

import api_schemas.systems
from api_schemas import JobSpec
from api_schemas.systems import SHARED_MODULES, SYSTEMS


def test_every_descriptor_module_is_a_system_and_the_engine_solves_each() -> None:
    from engine.systems import SOLVE

    modules = {
        m.name
        for m in pkgutil.iter_modules(api_schemas.systems.__path__)
        if m.name not in SHARED_MODULES
    }
    assert modules == set(SYSTEMS) == set(SOLVE)
    engine_dir = Path(__file__).resolve().parents[1] / "engine" / "systems"
    for name, model in SYSTEMS.items():
        assert get_args(model.model_fields["system"].annotation) == (name,)
        assert (engine_dir / f"{name}.py").is_file()
        assert callable(SOLVE[name])


def test_the_spec_schema_offers_exactly_these_systems() -> None:
    schema = JobSpec.model_json_schema()
    mapping = schema["properties"]["model"]["discriminator"]["mapping"]
    assert set(mapping) == set(SYSTEMS)
