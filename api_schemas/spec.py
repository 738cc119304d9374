"""Job spec: the sensing-model descriptor, reconstruction options and requested outputs."""

from __future__ import annotations

import json
import math
from enum import StrEnum
from typing import Annotated, Any, Literal, Union

from pydantic import Field, ValidationError, model_validator

from api_schemas.errors import InputProblem
from api_schemas.layout import InputLayout, canonical_order
from api_schemas.model_base import Strict as _Strict
from api_schemas.systems import SYSTEMS


class OutputKind(StrEnum):
    npy = "npy"
    tiff = "tiff"
    preview = "preview"


# one descriptor per system, found in api_schemas.systems: the discriminated union of them all
SensingModel = Annotated[Union[tuple(SYSTEMS.values())], Field(discriminator="system")]  # noqa: UP007


def system_roles(model: type[_Strict]) -> dict:
    """A system's input roles and their canonical axis letters (one string per rank)."""
    return {
        "required_roles": list(model.required_roles),
        "optional_roles": list(model.optional_roles),
        "role_axes": {role: list(orders) for role, orders in model.role_axes.items()},
    }


SATURATION_SYSTEMS = ("coded_exposure", "p2c2")  # honour recon.saturation_level, bad_pixels
# values besides the default that ask a system for nothing it would have to do
INERT_RECON_VALUES = {"saturation_level": (None,), "noise_sigma": (0.0,)}


def honoured_recon_options(model: type[_Strict]) -> tuple[str, ...]:
    """The recon options a sensing model's system reads (its JSON Schema says the same)."""
    return tuple(model.model_config["json_schema_extra"]["honoured_recon_options"])


class ReconOptions(_Strict):
    prior: Literal[
        "auto", "tv", "tv_motion", "tv_3d", "dct_3d", "wavelet_3d", "nonlocal_lowrank"
    ] = Field(
        default="auto",
        description="coded_exposure: 'auto' is the quality mode (GAP-TV, then the non-local "
        "low-rank patch prior) unless time_budget_s is too short for it, then GAP-TV alone; "
        "'tv' is the published GAP-TV (fast mode).",
    )
    quality: Literal["auto", "fast", "balanced", "best"] = Field(
        default="auto",
        description="flexible_voxels: 'fast' is the motion-aware merge alone, 'balanced' "
        "(and 'auto') refines it with GAP and the non-local low-rank prior. "
        "coded_exposure: 'fast' is GAP-TV alone (the published GAP-TV); "
        "'balanced' adds 5 short rounds of the non-local low-rank prior; 'best' runs "
        "DeSCI's schedule, shortened (a noise level from 100/255 down, weighted nuclear "
        "norms at their fixed point, patches matched across +-2 frames), about 2.5 times "
        "balanced's time; "
        "'auto': balanced without a time budget, with one the best schedule shortened to "
        "fit it (fast when not even one round fits). coded_exposure with model.bayer: 'fast' "
        "is the colour GAP alone, 'balanced' (and 'auto') also tries each moving snapshot as "
        "one colour image panning at one velocity; it has no 'best'.",
    )
    solver: Literal["auto", "gap", "pdhg"] = "auto"
    max_iter: Annotated[int, Field(ge=1, le=100_000)] | None = None
    tol: Annotated[float, Field(gt=0)] | None = None
    precision: Literal["float32", "float64"] = "float32"
    device: Literal["any", "gpu"] = Field(
        default="any",
        description="gpu: run only on a worker with a GPU (refused at submission when none "
        "serves this deployment); any: the first free worker.",
    )
    time_budget_s: Annotated[float, Field(gt=0)] | None = None
    weight: Annotated[float, Field(ge=0)] | None = Field(
        default=None,
        description="Regularisation weight on the internal [0, 1] data scale; null: the "
        "system's published default.",
    )
    noise_sigma: Annotated[float, Field(ge=0)] | Literal["estimate"] | None = Field(
        default=None,
        description="Standard deviation of the measurement noise, in the measurements' units, "
        "or 'estimate' (coded_exposure: from the capture, by local fits of the code; the "
        "report says how). coded_exposure's quality mode then weighs the data against its "
        "denoiser's level instead of fitting the noise; PDHG picks its weight by the "
        "discrepancy principle. flexible_voxels (a number): the pixels read still at full "
        "resolution are TV-denoised at the weight with the lowest SURE. p2c2 (a number): its GAP "
        "runs stop where the fit misses the measurements by the noise (the discrepancy "
        "principle) instead of fitting it; not with recon.max_iter, which fixes their length.",
    )
    saturation_level: Annotated[float, Field(gt=0)] | Literal["auto"] | None = Field(
        default="auto",
        description="coded_exposure and p2c2: measurements at or above this value (input "
        "units) are clipped and leave the data term; 'auto': a level is found when at least "
        "0.1 % of the measurements sit within 0.5 % of the largest; null: off. The report "
        "gives model.saturated_pixels.",
    )
    data_scale: Annotated[float, Field(gt=0)] | None = Field(
        default=None,
        description="The input value that maps to 1.0 inside the engine (255 for 8-bit "
        "frames); null: estimated from the measurements.",
    )


class JobSpec(_Strict):
    model: SensingModel
    inputs: dict[str, InputLayout] = Field(
        default_factory=dict,
        description="Per input role, the array to read in a file that holds several (key) "
        'and its stored axis order (axes), e.g. {"measurements": {"key": "meas", '
        '"axes": "HWK"}}.',
    )
    recon: ReconOptions = Field(default_factory=ReconOptions)
    outputs: list[OutputKind] = Field(
        default_factory=lambda: [OutputKind.npy, OutputKind.tiff, OutputKind.preview]
    )

    @property
    def system(self) -> str:
        return self.model.system

    def all_roles(self) -> tuple[str, ...]:
        return self.model.required_roles + self.model.optional_roles

    @model_validator(mode="after")
    def _check_options(self) -> JobSpec:
        if getattr(self.model, "bayer", None) is not None:
            recon = self.recon
            if recon.prior not in ("auto", "tv") or recon.solver == "pdhg":
                raise ValueError(
                    "a Bayer capture is reconstructed by GAP with colour-coupled TV: leave "
                    "recon.prior at auto or tv and recon.solver at auto or gap"
                )
            if recon.noise_sigma:  # 0 says noise-free, which is what its GAP assumes
                # measured on colour scenes seeds 0-5 at 0-5 % noise: the best TV weight did
                # not grow with the noise, and GAP stopped where its residual meets the noise
                # lost to its full run (README, colour)
                raise ValueError(
                    "recon.noise_sigma is not used with model.bayer: the colour GAP has no "
                    "step that a noise level would change for the better (a larger weight or "
                    "stopping at the noise level did worse on noisy colour scenes), and a still "
                    "snapshot is denoised at its own noise estimate; leave noise_sigma out"
                )
        if self.recon.noise_sigma == "estimate" and self.system != "coded_exposure":
            raise ValueError(
                f"recon.noise_sigma 'estimate' is for coded_exposure; for {self.system!r} give "
                "the noise level as a number (in the measurements' units) or leave it out"
            )
        if self.system == "p2c2" and self.recon.noise_sigma and self.recon.max_iter:
            raise ValueError(
                "recon.noise_sigma and recon.max_iter both set how long p2c2's GAP runs are "
                "(the noise level stops them where the fit reaches it): give one of them"
            )
        self._check_quality()
        level = self.recon.saturation_level
        if level not in ("auto", None) and self.system not in SATURATION_SYSTEMS:
            raise ValueError(
                f"recon.saturation_level is for {' and '.join(SATURATION_SYSTEMS)}; system "
                f"{self.system!r} does not model clipping, so leave it out"
            )
        self._check_honoured()
        return self

    def _check_honoured(self) -> None:
        """Every recon option set to something but its inert value is one the system reads."""
        honoured = honoured_recon_options(type(self.model))
        for name, field in ReconOptions.model_fields.items():
            value = getattr(self.recon, name)
            if (
                name in honoured
                or value == field.default
                or value in INERT_RECON_VALUES.get(name, ())
            ):
                continue
            raise ValueError(
                f"recon.{name} is not used by system {self.system!r}, so it would be ignored: "
                f"leave it out (this system honours recon.{', recon.'.join(sorted(honoured))})"
            )

    def _check_quality(self) -> None:
        recon, quality = self.recon, self.recon.quality
        if quality == "auto":
            return
        two_levels = {
            "flexible_voxels": "'fast' (the motion-aware merge) or 'balanced' (the merge "
            "refined by the non-local prior, as auto)",
            "multi_exposure": "'fast' (the joint TV or l2 deconvolution) or 'balanced' (TV "
            "refined by the non-local prior where leaving each frame out says it predicts "
            "better, as auto)",
            "a Bayer coded_exposure capture": "'fast' (the colour GAP alone) or 'balanced' "
            "(one snapshot's panning candidate tried too, as auto)",
        }
        colour = self.system == "coded_exposure" and getattr(self.model, "bayer", None)
        name = "a Bayer coded_exposure capture" if colour else self.system
        if name in two_levels:
            if quality == "best":
                raise ValueError(
                    f"recon.quality for {name} is {two_levels[name]}; it has no 'best'"
                )
            return
        if self.system != "coded_exposure":
            raise ValueError(
                "recon.quality is for coded_exposure, flexible_voxels and multi_exposure; "
                f"{self.system!r} has one reconstruction, so leave recon.quality at auto"
            )
        allowed = ("auto", "tv") if quality == "fast" else ("auto", "nonlocal_lowrank")
        if recon.prior not in allowed or recon.solver == "pdhg":
            raise ValueError(
                f"recon.quality {quality!r} is GAP with "
                + ("TV" if quality == "fast" else "the non-local low-rank prior")
                + f"; it cannot run with recon.prior {recon.prior!r} and recon.solver "
                f"{recon.solver!r} (leave them at auto, or drop recon.quality)"
            )

    @model_validator(mode="after")
    def _check_inputs(self) -> JobSpec:
        known = self.all_roles()
        for role, layout in self.inputs.items():
            if role not in known:
                raise ValueError(
                    f"inputs names role {role!r}, which system {self.system!r} does not have; "
                    f"its roles are: {', '.join(known)}"
                )
            if layout.axes is not None:
                try:
                    canonical_order(self.model.role_axes[role], role, layout.axes)
                except InputProblem as exc:
                    raise ValueError(exc.detail.rstrip(".")) from None
        return self


def _first_error_sentence(err: ValidationError) -> str:
    first = err.errors()[0]
    where = ".".join(str(p) for p in first["loc"])
    message = first["msg"].removeprefix("Value error, ")
    return f"spec field '{where}': {message}." if where else f"spec: {message}."


def _refuse_constant(name: str) -> None:
    raise InputProblem(f"the JSON holds {name}, which is not a finite number; send finite numbers.")


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        _refuse_constant(text)
    return value


def load_json(raw: str | bytes, what: str = "spec") -> Any:
    """JSON as a client sent it, every failure one InputProblem sentence: not UTF-8, not JSON,
    nested too deeply, an integer of thousands of digits, a non-finite number."""
    if isinstance(raw, bytes):
        try:
            raw = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise InputProblem(f"{what} is not UTF-8 text; send it as UTF-8 JSON.") from None
    try:
        return json.loads(raw, parse_constant=_refuse_constant, parse_float=_finite_float)
    except json.JSONDecodeError as exc:
        raise InputProblem(f"{what} is not valid JSON ({exc.msg} at position {exc.pos}).") from exc
    except RecursionError:
        raise InputProblem(f"{what} is nested too deeply to be read.") from None
    except InputProblem:
        raise
    except ValueError:  # int() past Python's digit limit
        raise InputProblem(f"{what} holds a number with too many digits to read.") from None


def parse_spec(raw: str | bytes | dict[str, Any]) -> JobSpec:
    """Parse a job spec, turning every failure into one InputProblem sentence."""
    if isinstance(raw, str | bytes):
        raw = load_json(raw)
    if not isinstance(raw, dict):
        raise InputProblem("spec must be a JSON object with 'model', 'recon' and 'outputs'.")
    model = raw.get("model")
    if not isinstance(model, dict) or "system" not in model:
        raise InputProblem(
            "spec.model.system is missing; set it to one of: " + ", ".join(sorted(SYSTEMS)) + "."
        )
    system = model["system"]
    if not isinstance(system, str) or system not in SYSTEMS:
        raise InputProblem(
            f"unknown system {repr(system)[:64]}; known systems: "
            + ", ".join(sorted(SYSTEMS))
            + "."
        )
    try:
        return JobSpec.model_validate(raw)
    except ValidationError as exc:
        raise InputProblem(_first_error_sentence(exc)) from exc
    except RecursionError:
        raise InputProblem("spec is nested too deeply to be read.") from None
