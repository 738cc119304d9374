"""multi_exposure descriptor (Agrawal, Xu, Raskar: invertible motion blur in video)."""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

from pydantic import Field, model_validator

from api_schemas.errors import InputProblem
from api_schemas.model_base import Shape, Strict, check_truth, honouring


class MultiExposureModel(Strict):
    """K frames of one scene moving at constant velocity, each blurred by a box of length
    blur_lengths_px[k] along direction_deg (its exposure times the speed), brightness
    normalised per frame. The frames need not be registered: each box may sit anywhere along
    the motion (frame_offsets_px), and the scene goes on past the frame's border."""

    model_config = honouring("max_iter", "tol", "time_budget_s", "weight", "data_scale", "quality")

    system: Literal["multi_exposure"] = "multi_exposure"
    blur_lengths_px: list[Annotated[float, Field(ge=0, le=1000)]] | Literal["estimate"]
    direction_deg: float | None = Field(
        default=0.0,
        description="Motion direction, degrees counter-clockwise from +x (columns); null with "
        "blur_lengths_px 'estimate': searched too.",
    )
    exposures: list[Annotated[float, Field(gt=0)]] | None = Field(
        default=None,
        description="Relative exposure times (K), needed by 'estimate': the lengths are "
        "speed x exposure; a first speed from the residual of the joint model with the "
        "boxes centred or (with frame_offsets_px 'estimate') each starting at its exposure, "
        "then (three frames or more) the speed whose fit best predicts each frame left out, "
        "refined where the frames blurred by each other's boxes agree best. With two frames "
        "only the refinement runs, and smooth fields are often read short; give the lengths "
        "if known.",
    )
    max_blur_px: Annotated[float, Field(gt=0, le=1000)] = Field(
        default=40.0, description="'estimate' searches lengths up to this for the longest frame."
    )
    regularizer: Literal["auto", "tv", "l2"] = Field(
        default="auto",
        description="'tv' (isotropic TV, by ADMM), 'l2' (Tikhonov on the gradient, closed "
        "form) or 'auto': whichever predicts each frame left out better from the others "
        "(TV for one frame, and with recon.weight given: the weight is taken as TV's).",
    )
    frame_weights: Literal["noise", "exposure", "equal"] = Field(
        default="noise",
        description="'noise': each frame's data term weighted by 1/sigma_k^2, sigma_k its "
        "noise estimated from the frame itself (MAD of the finest wavelet band); 'exposure': "
        "(L_k / L_max)^2, as for brightness-normalised read-noise-limited frames; 'equal'.",
    )
    frame_offsets_px: list[float] | Literal["estimate"] | None = Field(
        default="estimate",
        description="Where each frame's blur box is centred along the motion, px (the "
        "result is the scene at their mean). null: all at one point (registered at the box "
        "centres); 'estimate': found from the frames, sub-pixel, where each pair of frames, "
        "each blurred by the other's box, agree best (after the blur lengths, when those are "
        "estimated too); covers boxes that start where each frame's exposure starts.",
    )

    required_roles: ClassVar[tuple[str, ...]] = ("measurements",)
    optional_roles: ClassVar[tuple[str, ...]] = ("ground_truth",)
    # each role's canonical axis order, one per accepted rank (api_schemas.layout)
    role_axes: ClassVar[dict[str, tuple[str, ...]]] = {
        "measurements": ("KHW",),
        "ground_truth": ("HW",),
    }

    @model_validator(mode="after")
    def _check(self) -> MultiExposureModel:
        if self.blur_lengths_px == "estimate":
            if self.exposures is None:
                raise ValueError(
                    "blur_lengths_px 'estimate' needs exposures (the K relative exposure "
                    "times): the lengths are one speed times them"
                )
        elif self.direction_deg is None:
            raise ValueError("direction_deg may be null only with blur_lengths_px 'estimate'")
        if isinstance(self.frame_offsets_px, list) and len(self.frame_offsets_px) != (
            self.frame_count()
        ):
            raise ValueError("frame_offsets_px needs one offset per frame")
        return self

    def frame_count(self) -> int | None:
        if self.blur_lengths_px == "estimate":
            return len(self.exposures)
        return len(self.blur_lengths_px)

    def result_shape(self, shapes: dict[str, Shape]) -> Shape:
        meas = tuple(shapes["measurements"])
        if len(meas) == 2:
            meas = (1, *meas)
        if len(meas) != 3:
            raise InputProblem(
                f"measurements must be (K, H, W); got shape {list(shapes['measurements'])}.",
                role="measurements",
            )
        what = "blur_lengths_px" if self.blur_lengths_px != "estimate" else "exposures"
        if meas[0] != self.frame_count():
            raise InputProblem(
                f"measurements hold {meas[0]} frames but {what} has {self.frame_count()} "
                "entries; give one per frame.",
                role="measurements",
            )
        return check_truth(shapes, meas[1:], "(H, W)")
