"""Job spec: the sensing-model descriptor, reconstruction options and requested outputs."""

from __future__ import annotations

import json
import math
from enum import StrEnum
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import Field, ValidationError, model_validator

from api_schemas.coded_strobing import CodedStrobingModel
from api_schemas.cs_lds import CsLdsModel
from api_schemas.errors import InputProblem
from api_schemas.layout import InputLayout, canonical_order
from api_schemas.model_base import Shape, check_bad_pixels, check_mask_values
from api_schemas.model_base import Strict as _Strict
from api_schemas.model_base import check_truth as _check_truth
from api_schemas.multi_exposure import MultiExposureModel
from api_schemas.single_pixel import SinglePixelModel
from api_schemas.structured_light import StructuredLightModel


class OutputKind(StrEnum):
    npy = "npy"
    tiff = "tiff"
    preview = "preview"


MAX_MASK_OFFSET_PX = 64.0
_OFFSET_PX = Annotated[float, Field(ge=-MAX_MASK_OFFSET_PX, le=MAX_MASK_OFFSET_PX)]
# coded_exposure and p2c2 share it
MaskOffset = Annotated[
    tuple[_OFFSET_PX, _OFFSET_PX] | Literal["estimate"] | None,
    Field(
        description="Mask drift between calibration and capture: null (the mask as given), "
        "[dy, dx] in pixels (the given mask shifted by (dy, dx) like numpy.roll, sub-pixel "
        "by bilinear interpolation), or 'estimate' (whole pixels within +-3 px scored by a short "
        "GAP-TV, then refined to 0.01 px; the report gives the offset and the score grid)."
    ),
]

# coded_exposure and p2c2 share it
Bayer = Annotated[
    Literal["RGGB", "GRBG", "GBRG", "BGGR"] | None,
    Field(
        description="A colour sensor: its 2x2 filter pattern read row by row from sensor pixel "
        "(0, 0). The measurements are then the raw mosaic and the result (K*T, H, W, 3) linear "
        "RGB, reconstructed at full resolution with 3-D TV on luminance and (more strongly) "
        "chroma. For p2c2 the filters sit on the coarse sensor's pixels, so each one colours a "
        "spatial_factor x spatial_factor block of the mask; each Bayer plane is first "
        "reconstructed as its own mono p2c2, then all three colours refined together."
    ),
]


class CodedExposureModel(_Strict):
    """Pixel-wise coded exposure (Hitomi et al.; CACTI): y_k = sum_t mask_t * x_{kT+t}."""

    system: Literal["coded_exposure"] = "coded_exposure"
    bayer: Bayer = None
    mask_offset: MaskOffset = None

    required_roles: ClassVar[tuple[str, ...]] = ("measurements", "mask")
    optional_roles: ClassVar[tuple[str, ...]] = ("ground_truth", "bad_pixels")
    # each role's canonical axis order, one per accepted rank (api_schemas.layout)
    role_axes: ClassVar[dict[str, tuple[str, ...]]] = {
        "measurements": ("KHW", "HW"),
        "mask": ("THW",),
        "ground_truth": ("THW", "THWC"),
        "bad_pixels": ("HW",),
    }

    def result_shape(self, shapes: dict[str, Shape]) -> Shape:
        """Check the roles' shapes against each other and return the result's shape."""
        mask = shapes["mask"]
        meas = shapes["measurements"]
        if len(mask) != 3:
            raise InputProblem(
                f"mask must be 3-D (T, H, W); got shape {list(mask)}. "
                "Stack the sub-frame codes along the first axis.",
                role="mask",
            )
        if len(meas) == 2:
            meas = (1, *meas)
        if len(meas) != 3:
            raise InputProblem(
                "measurements must be (K, H, W) or (H, W); got shape "
                f"{list(shapes['measurements'])}.",
                role="measurements",
            )
        if meas[1:] != mask[1:]:
            raise InputProblem(
                f"measurements frames are {meas[1]}x{meas[2]} but mask frames are "
                f"{mask[1]}x{mask[2]}; both must have the same (H, W).",
                role="measurements",
            )
        result = (meas[0] * mask[0], mask[1], mask[2])
        if self.bayer is None:
            return _check_truth(shapes, result, "(K*T, H, W)")
        return _bayer_result(shapes, result, (mask[1], mask[2]))

    def check_values(self, inputs: dict[str, np.ndarray]) -> None:
        check_mask_values(inputs["mask"])
        check_bad_pixels(inputs)


class FlexibleVoxelsModel(_Strict):
    """Flexible voxels (Gupta et al.): in each b x b block, pixel (i, j) integrates only during
    sub-interval firing_order[i, j] of the K = b*b sub-intervals of every frame."""

    system: Literal["flexible_voxels"] = "flexible_voxels"
    block: Annotated[int, Field(ge=1, le=16)] = 4
    firing_order: list[list[int]] | None = Field(
        default=None,
        description="b x b integers, a permutation of 0..b*b-1; null: the multi-resolution "
        "order (b a power of two), in which every bin of every temporal factor is spread "
        "evenly over the block.",
    )

    required_roles: ClassVar[tuple[str, ...]] = ("measurements",)
    optional_roles: ClassVar[tuple[str, ...]] = ("ground_truth",)
    # each role's canonical axis order, one per accepted rank (api_schemas.layout)
    role_axes: ClassVar[dict[str, tuple[str, ...]]] = {
        "measurements": ("FHW", "HW"),
        "ground_truth": ("THW",),
    }

    @model_validator(mode="after")
    def _check_order(self) -> FlexibleVoxelsModel:
        b, k = self.block, self.block * self.block
        if self.firing_order is None:
            if b & (b - 1):
                raise ValueError(
                    f"block {b} is not a power of two, so there is no default firing order; "
                    "give firing_order as a b x b permutation of 0..b*b-1"
                )
            return self
        rows = self.firing_order
        if len(rows) != b or any(len(r) != b for r in rows):
            raise ValueError(f"firing_order must be {b} x {b} (the block size)")
        if sorted(v for r in rows for v in r) != list(range(k)):
            raise ValueError(
                f"firing_order must be a permutation of 0..{k - 1}: every sub-interval exactly "
                "once per block"
            )
        return self

    def result_shape(self, shapes: dict[str, Shape]) -> Shape:
        meas = tuple(shapes["measurements"])
        if len(meas) == 2:
            meas = (1, *meas)
        if len(meas) != 3:
            raise InputProblem(
                "measurements must be (F, H, W) or (H, W); got shape "
                f"{list(shapes['measurements'])}.",
                role="measurements",
            )
        b = self.block
        if meas[1] % b or meas[2] % b:
            raise InputProblem(
                f"measurements frames are {meas[1]}x{meas[2]}, not divisible by the block {b}; "
                f"crop them to a multiple of {b}.",
                role="measurements",
            )
        result = (meas[0] * b * b, meas[1], meas[2])
        return _check_truth(shapes, result, "(F*b*b, H, W)")


class P2C2Model(_Strict):
    """Programmable pixel compressive camera (Reddy et al.): the coded-exposure sum of each
    snapshot, then summed over s x s pixel blocks by a low-resolution sensor."""

    system: Literal["p2c2"] = "p2c2"
    spatial_factor: Annotated[int, Field(ge=1, le=16)] = 2
    flow_iterations: Annotated[int, Field(ge=0, le=10)] = 2
    mask_offset: MaskOffset = None
    bayer: Bayer = None

    required_roles: ClassVar[tuple[str, ...]] = ("measurements", "mask")
    optional_roles: ClassVar[tuple[str, ...]] = ("ground_truth", "bad_pixels")
    # each role's canonical axis order, one per accepted rank (api_schemas.layout)
    role_axes: ClassVar[dict[str, tuple[str, ...]]] = {
        "measurements": ("KHW", "HW"),
        "mask": ("THW",),
        "ground_truth": ("THW", "THWC"),
        "bad_pixels": ("HW",),
    }

    def result_shape(self, shapes: dict[str, Shape]) -> Shape:
        mask = tuple(shapes["mask"])
        meas = tuple(shapes["measurements"])
        s = self.spatial_factor
        if len(mask) != 3:
            raise InputProblem(f"mask must be 3-D (T, H, W); got shape {list(mask)}.", role="mask")
        if mask[1] % s or mask[2] % s:
            raise InputProblem(
                f"mask frames are {mask[1]}x{mask[2]}, not divisible by spatial_factor {s}.",
                role="mask",
            )
        if len(meas) == 2:
            meas = (1, *meas)
        expected = (mask[1] // s, mask[2] // s)
        if len(meas) != 3 or meas[1:] != expected:
            raise InputProblem(
                f"measurements must be (K, {expected[0]}, {expected[1]}): the mask's "
                f"{mask[1]}x{mask[2]} divided by spatial_factor {s}; got shape "
                f"{list(shapes['measurements'])}.",
                role="measurements",
            )
        result = (meas[0] * mask[0], mask[1], mask[2])
        if self.bayer is None:
            return _check_truth(shapes, result, "(K*T, H, W)")
        return _bayer_result(shapes, result, expected)

    def check_values(self, inputs: dict[str, np.ndarray]) -> None:
        check_mask_values(inputs["mask"])
        check_bad_pixels(inputs)


def _bayer_result(shapes: dict[str, Shape], result: Shape, sensor: tuple[int, int]) -> Shape:
    """A colour capture's result shape, once the sensor's frames hold whole 2x2 cells."""
    if sensor[0] % 2 or sensor[1] % 2:
        raise InputProblem(
            f"a Bayer mosaic has whole 2x2 cells; the sensor's frames {sensor[0]}x{sensor[1]} "
            "are not even on both sides: crop a row or column.",
            role="measurements",
        )
    return _check_truth(shapes, (*result, 3), "(K*T, H, W, 3), linear RGB")


SensingModel = Annotated[
    CodedExposureModel
    | FlexibleVoxelsModel
    | P2C2Model
    | CodedStrobingModel
    | MultiExposureModel
    | CsLdsModel
    | SinglePixelModel
    | StructuredLightModel,
    Field(discriminator="system"),
]
SYSTEMS: dict[str, type[_Strict]] = {
    "coded_exposure": CodedExposureModel,
    "flexible_voxels": FlexibleVoxelsModel,
    "p2c2": P2C2Model,
    "coded_strobing": CodedStrobingModel,
    "multi_exposure": MultiExposureModel,
    "cs_lds": CsLdsModel,
    "single_pixel": SinglePixelModel,
    "structured_light": StructuredLightModel,
}


def system_roles(model: type[_Strict]) -> dict:
    """A system's input roles and their canonical axis letters (one string per rank)."""
    return {
        "required_roles": list(model.required_roles),
        "optional_roles": list(model.optional_roles),
        "role_axes": {role: list(orders) for role, orders in model.role_axes.items()},
    }


SATURATION_SYSTEMS = ("coded_exposure", "p2c2")  # honour recon.saturation_level, bad_pixels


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
        description="coded_exposure: 'fast' is GAP-TV alone (the published GAP-TV); "
        "'balanced' adds 5 short rounds of the non-local low-rank prior; 'best' runs "
        "DeSCI's schedule, shortened (a noise level from 100/255 down, weighted nuclear "
        "norms at their fixed point, patches matched across +-2 frames), about 2.5 times "
        "balanced's time; "
        "'auto': balanced without a time budget, with one the best schedule shortened to "
        "fit it (fast when not even one round fits).",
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
        "discrepancy principle.",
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
            if recon.prior not in ("auto", "tv") or recon.solver == "pdhg" or recon.noise_sigma:
                raise ValueError(
                    "a Bayer capture is reconstructed by GAP with colour-coupled TV: leave "
                    "recon.prior at auto or tv, recon.solver at auto or gap, and noise_sigma out"
                )
        if self.recon.noise_sigma == "estimate" and self.system != "coded_exposure":
            raise ValueError(
                f"recon.noise_sigma 'estimate' is for coded_exposure; for {self.system!r} give "
                "the noise level as a number (in the measurements' units) or leave it out"
            )
        self._check_quality()
        level = self.recon.saturation_level
        if level not in ("auto", None) and self.system not in SATURATION_SYSTEMS:
            raise ValueError(
                f"recon.saturation_level is for {' and '.join(SATURATION_SYSTEMS)}; system "
                f"{self.system!r} does not model clipping, so leave it out"
            )
        return self

    def _check_quality(self) -> None:
        recon, quality = self.recon, self.recon.quality
        if quality == "auto":
            return
        if self.system != "coded_exposure" or getattr(self.model, "bayer", None) is not None:
            what = "a Bayer capture" if self.system == "coded_exposure" else repr(self.system)
            raise ValueError(
                f"recon.quality is for monochrome coded_exposure; {what} has one "
                "reconstruction, so leave recon.quality at auto"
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
