"""What every sensing-model descriptor shares: strict fields and the ground-truth shape check."""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict

from api_schemas.errors import InputProblem

Shape = tuple[int, ...]


class Strict(BaseModel):
    # a weight or budget of Infinity/NaN would be stored as null and silently run the default
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


# recon options every system honours: the engine's arithmetic and where the job runs
UNIVERSAL_RECON_OPTIONS = ("precision", "device")


def honouring(*options: str) -> ConfigDict:
    """A sensing model's config that says in its JSON Schema which recon options it honours
    (api_schemas.spec.JobSpec refuses any other set to something but its default)."""
    return ConfigDict(
        extra="forbid",
        allow_inf_nan=False,
        json_schema_extra={"honoured_recon_options": sorted({*options, *UNIVERSAL_RECON_OPTIONS})},
    )


def check_truth(shapes: dict[str, Shape], result: Shape, layout: str) -> Shape:
    """ground_truth, when given, must have the result's shape."""
    truth = shapes.get("ground_truth")
    if truth is not None and tuple(truth) != result:
        raise InputProblem(
            f"ground_truth has shape {list(truth)} but the result will be {list(result)} "
            f"{layout}; give the video the measurements were made from.",
            role="ground_truth",
        )
    return result


def check_mask_values(mask: np.ndarray) -> None:
    """A coded-exposure mask is a transmission per sub-frame and pixel: 0/1, or calibrated
    floats (a real CACTI mask measured through the optics reaches about 2), used exactly as
    given; never negative, and not all zero."""
    mask = np.asarray(mask)
    if mask.min() < 0:
        index = np.unravel_index(int(np.argmin(mask)), mask.shape)
        raise InputProblem(
            f"mask has {float(mask[index]):g} at index {[int(i) for i in index]}; a mask is the "
            "light each pixel lets through in each sub-frame and cannot be negative (send 0/1 "
            "or calibrated transmissions >= 0).",
            role="mask",
        )
    if not mask.any():
        raise InputProblem("mask is all zero: no light reaches the sensor.", role="mask")


def check_bad_pixels(inputs: dict[str, np.ndarray]) -> None:
    """bad_pixels: (h, w) of the sensor (the measurements' frames), True / 1 where a pixel is
    hot or dead; those measurements leave the data term."""
    bad = inputs.get("bad_pixels")
    if bad is None:
        return
    frame = tuple(np.shape(inputs["measurements"])[-2:])
    if bad.shape != frame:
        raise InputProblem(
            f"bad_pixels has shape {list(bad.shape)} but the sensor's frames are "
            f"{list(frame)}; send one flag per sensor pixel.",
            role="bad_pixels",
        )
    if bad.dtype != bool and not np.isin(bad, (0, 1)).all():
        raise InputProblem(
            "bad_pixels must be boolean or 0/1 (1: a hot or dead pixel to leave out).",
            role="bad_pixels",
        )
    if np.asarray(bad, bool).all():
        raise InputProblem(
            "bad_pixels marks every pixel bad: nothing is left to use.", role="bad_pixels"
        )
