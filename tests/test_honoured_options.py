"""Every recon option is honoured or refused: each sensing model says in its JSON Schema which
recon options its system reads, and a spec that sets any other to something but its default
is refused with a sentence naming the option and the system."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from api_schemas import JobSpec
from api_schemas.spec import SYSTEMS, ReconOptions, honoured_recon_options

MODELS = {
    "coded_strobing": {"slots_per_frame": 4, "slot_seconds": 0.001, "period_seconds": 0.01},
    "multi_exposure": {"blur_lengths_px": [3, 5]},
    "cs_lds": {"frame_shape": [8, 8]},
    "single_pixel": {"image_shape": [8, 8]},
}
# a value that asks something of a system, for each option
ASKING = {
    "prior": "tv",
    "quality": "fast",
    "solver": "gap",
    "max_iter": 7,
    "tol": 1e-3,
    "time_budget_s": 5.0,
    "weight": 0.01,
    "noise_sigma": 0.5,
    "saturation_level": 200.0,
    "data_scale": 255.0,
    "precision": "float64",
    "device": "gpu",
}
CASES = [
    (system, option)
    for system, model in SYSTEMS.items()
    for option in ReconOptions.model_fields
    if option not in honoured_recon_options(model)
]


def _spec(system: str, **recon) -> dict:
    return {"model": {"system": system, **MODELS.get(system, {})}, "recon": recon}


def test_every_option_has_an_asking_value_and_every_system_a_model() -> None:
    assert set(ASKING) == set(ReconOptions.model_fields)
    for system in SYSTEMS:
        JobSpec.model_validate(_spec(system))
    assert CASES  # some system reads fewer than all of them


@pytest.mark.parametrize(("system", "option"), CASES)
def test_an_option_a_system_does_not_read_is_refused(system: str, option: str) -> None:
    with pytest.raises(ValidationError) as refused:
        JobSpec.model_validate(_spec(system, **{option: ASKING[option]}))
    # the generic sentence, or an older, more specific one; both name the option and system
    message = str(refused.value)
    assert f"recon.{option}" in message and f"'{system}'" in message, message


@pytest.mark.parametrize("system", list(SYSTEMS))
def test_the_options_a_system_reads_are_accepted_and_in_its_schema(system: str) -> None:
    honoured = honoured_recon_options(SYSTEMS[system])
    schema = JobSpec.model_json_schema()["$defs"][SYSTEMS[system].__name__]
    assert schema["honoured_recon_options"] == list(honoured)
    for option in honoured:
        if option in ("quality", "solver", "prior") and system == "coded_exposure":
            continue  # their combinations have their own rules (test_coded_exposure.py)
        JobSpec.model_validate(_spec(system, **{option: ASKING[option]}))


def test_structured_light_honours_a_time_budget() -> None:
    import engine
    from scenes import simulate_structured_light

    capture = simulate_structured_light(depth=48, height=24, width=24, patterns=12)
    spec = {
        "model": {"system": "structured_light", "method": "cs_both"},
        "recon": {"time_budget_s": 0.05, "max_iter": 100_000, "tol": 1e-12},
    }
    result = engine.reconstruct(spec, capture)
    # stopped by the budget, far short of the 100 000 iterations it was allowed
    assert result.report.solver.iterations < 100_000
    assert "budget" in result.report.solver.stop_reason
