"""p2c2 descriptor (Reddy et al.): per-pixel coded exposure on a coarse sensor."""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field

from api_schemas.errors import InputProblem
from api_schemas.model_base import Shape, check_bad_pixels, check_mask_values, honouring
from api_schemas.model_base import Strict as _Strict
from api_schemas.model_base import check_truth as _check_truth
from api_schemas.systems.shared import Bayer, MaskOffset, bayer_result


class P2C2Model(_Strict):
    """Programmable pixel compressive camera (Reddy et al.): the coded-exposure sum of each
    snapshot, then summed over s x s pixel blocks by a low-resolution sensor."""

    model_config = honouring("max_iter", "weight", "saturation_level", "data_scale", "noise_sigma")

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
        return bayer_result(shapes, result, expected)

    def check_values(self, inputs: dict[str, np.ndarray]) -> None:
        check_mask_values(inputs["mask"])
        check_bad_pixels(inputs)
