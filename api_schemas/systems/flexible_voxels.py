"""flexible_voxels descriptor (Gupta et al.): one coded capture read at several space-time
resolutions."""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

from pydantic import Field, model_validator

from api_schemas.errors import InputProblem
from api_schemas.model_base import Shape, honouring
from api_schemas.model_base import Strict as _Strict
from api_schemas.model_base import check_truth as _check_truth


class FlexibleVoxelsModel(_Strict):
    """Flexible voxels (Gupta et al.): in each b x b block, pixel (i, j) integrates only during
    sub-interval firing_order[i, j] of the K = b*b sub-intervals of every frame."""

    model_config = honouring("quality", "noise_sigma")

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
