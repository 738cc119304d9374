"""What every sensing-model descriptor shares: strict fields and the ground-truth shape check."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict

from api_schemas.errors import InputProblem

Shape = tuple[int, ...]


class Strict(BaseModel):
    # a weight or budget of Infinity/NaN would be stored as null and silently run the default
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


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
