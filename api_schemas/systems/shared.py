"""What several systems' descriptors share: mask drift and colour sensors."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field

from api_schemas.errors import InputProblem
from api_schemas.model_base import Shape
from api_schemas.model_base import check_truth as _check_truth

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


def bayer_result(shapes: dict[str, Shape], result: Shape, sensor: tuple[int, int]) -> Shape:
    """A colour capture's result shape, once the sensor's frames hold whole 2x2 cells."""
    if sensor[0] % 2 or sensor[1] % 2:
        raise InputProblem(
            f"a Bayer mosaic has whole 2x2 cells; the sensor's frames {sensor[0]}x{sensor[1]} "
            "are not even on both sides: crop a row or column.",
            role="measurements",
        )
    return _check_truth(shapes, (*result, 3), "(K*T, H, W, 3), linear RGB")
