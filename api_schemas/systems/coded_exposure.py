"""coded_exposure descriptor: pixel-wise coded exposure (Hitomi et al.; CACTI)."""

from __future__ import annotations

from typing import ClassVar, Literal

import numpy as np

from api_schemas.errors import InputProblem
from api_schemas.model_base import Shape, check_bad_pixels, check_mask_values, honouring
from api_schemas.model_base import Strict as _Strict
from api_schemas.model_base import check_truth as _check_truth
from api_schemas.systems.shared import Bayer, MaskOffset, bayer_result


class CodedExposureModel(_Strict):
    """Pixel-wise coded exposure (Hitomi et al.; CACTI): y_k = sum_t mask_t * x_{kT+t}."""

    model_config = honouring(
        "prior",
        "quality",
        "solver",
        "max_iter",
        "tol",
        "time_budget_s",
        "weight",
        "noise_sigma",
        "saturation_level",
        "data_scale",
    )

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
        return bayer_result(shapes, result, (mask[1], mask[2]))

    def check_values(self, inputs: dict[str, np.ndarray]) -> None:
        check_mask_values(inputs["mask"])
        check_bad_pixels(inputs)
