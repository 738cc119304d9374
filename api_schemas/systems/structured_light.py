"""structured_light descriptor (Gu et al. 2008: compressive structured light for participating
media): m coded stripe patterns through a medium, one camera image per pattern."""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field

from api_schemas.errors import InputProblem
from api_schemas.model_base import Shape, Strict, check_truth, honouring

Side = Literal["left", "right", "top", "bottom"]
OPPOSITE = {"left": "right", "right": "left", "top": "bottom", "bottom": "top"}


class Attenuation(Strict):
    """The medium absorbs and scatters light away: a = exp(-sigma_t * optical depth) on the
    way from the projector (entering the volume at `projector_from`) and on to the camera
    (through the slices in front), optical depth in density units summed over voxels."""

    sigma_t: Annotated[float, Field(ge=0)] | None = Field(
        description="Extinction per unit density per voxel; null: estimated from the data "
        "(held-out patterns' prediction error over a range of values), which needs patterns "
        "projected from two opposite sides in the capture (projector_from, one side per "
        "pattern): from one side a denser medium explains the images as well."
    )
    iterations: Annotated[int, Field(ge=1, le=20)] = 3
    projector_from: Side | list[Side] = Field(
        default="left",
        description="The image edge the projector's light enters from: left (column 0), right, "
        "top (row 0) or bottom; one side for every pattern, or a list with one side per "
        "pattern (a capture with a projector, or a mirror, on each side).",
    )


class StructuredLightModel(Strict):
    """b_k(h, w) = sum_d patterns[k, d] * a(d, h, w) * rho(d, h, w): each camera ray crosses the
    D depth slices, slice 0 nearest the camera; pattern k lights slice d with patterns[k, d];
    a = 1 without attenuation. Per-row patterns (m, D, H): row h of the camera image is lit by
    patterns[k, d, h] (a projector to the left or right casting a 2-D code whose rows land on
    the camera's rows). Result: rho (D, H, W), or (T, D, H, W) for (T, m, H, W)."""

    model_config = honouring(
        "max_iter",
        "tol",
        "time_budget_s",
        "weight",
        "noise_sigma",
        "data_scale",
    )

    system: Literal["structured_light"] = "structured_light"
    method: Literal["auto", "ls", "nnls", "cs_value", "cs_gradient", "cs_both", "cs_3d"] = Field(
        default="auto",
        description="ls: minimum-norm least squares; nnls: nonnegative least squares; cs_value "
        "/ cs_gradient / cs_both: the smallest L1 norm of the density / of its differences along "
        "the ray / of both, nonnegative and consistent with the data, each ray alone; cs_3d: "
        "3-D TV, the L1 of the differences along rays and between neighbouring rays (weighted "
        "from the data), nonnegative and consistent with the data, over the whole volume; "
        "auto: the method whose reconstruction best predicts held-out patterns.",
    )
    attenuation: Attenuation | None = None
    temporal: Literal["independent", "smooth"] = Field(
        default="independent",
        description="(T, m, H, W) only: smooth adds temporal_weight x the L1 norm of each "
        "voxel's change between neighbouring time steps (cs_* methods); it helps a medium that "
        "changes little between steps (see the README's measurements).",
    )
    temporal_weight: Annotated[float, Field(gt=0)] = 1.0

    required_roles: ClassVar[tuple[str, ...]] = ("measurements", "patterns")
    optional_roles: ClassVar[tuple[str, ...]] = ("ground_truth",)
    # each role's canonical axis order, one per accepted rank (api_schemas.layout)
    role_axes: ClassVar[dict[str, tuple[str, ...]]] = {
        "measurements": ("MHW", "TMHW"),
        "patterns": ("MD", "MDH"),
        "ground_truth": ("DHW", "TDHW"),
    }

    def result_shape(self, shapes: dict[str, Shape]) -> Shape:
        meas = tuple(shapes["measurements"])
        pat = tuple(shapes["patterns"])
        if len(meas) not in (3, 4):
            raise InputProblem(
                "measurements must be (m, H, W), one camera image per pattern, or (T, m, H, W) "
                f"for a medium that changes; got shape {list(meas)}.",
                role="measurements",
            )
        if len(pat) not in (2, 3):
            raise InputProblem(
                "patterns must be (m, D): the light each pattern puts on each of the D depth "
                "slices, or (m, D, H): one code per camera row; "
                f"got shape {list(pat)}.",
                role="patterns",
            )
        m, depth = pat[:2]
        if len(pat) == 3:
            self._check_rows(pat[2], meas[-2])
        if meas[-3] != m:
            raise InputProblem(
                f"patterns has {m} patterns (rows) but measurements has {meas[-3]} images per "
                "time step; give one image per pattern.",
                role="patterns",
            )
        if depth < 2:
            raise InputProblem(
                f"patterns has D = {depth} depth slice; a volume needs at least 2 (D is the "
                "number of columns of patterns).",
                role="patterns",
            )
        if self.attenuation is not None:
            self._check_sides(m)
        h, w = meas[-2:]
        result = (depth, h, w) if len(meas) == 3 else (meas[0], depth, h, w)
        return check_truth(shapes, result, "(D, H, W)" if len(meas) == 3 else "(T, D, H, W)")

    def _check_rows(self, rows: int, height: int) -> None:
        if rows != height:
            raise InputProblem(
                f"patterns (m, D, H) has codes for {rows} camera rows but the images have "
                f"{height} rows; give one code per image row.",
                role="patterns",
            )
        if self.attenuation is None:
            return
        sides = self.attenuation.projector_from
        used = {sides} if isinstance(sides, str) else set(sides)
        if used & {"top", "bottom"}:
            raise InputProblem(
                "per-row patterns (m, D, H) need the projector's light to run along the image "
                "rows (attenuation.projector_from left or right); with the projector above or "
                "below, its code varies along the image's columns: transpose the images and "
                "the codes so that the light runs along rows.",
                role="patterns",
            )

    def _check_sides(self, m: int) -> None:
        att = self.attenuation
        sides = att.projector_from
        if not isinstance(sides, str) and len(sides) != m:
            raise InputProblem(
                f"attenuation.projector_from lists {len(sides)} sides but there are {m} "
                "patterns; give one side per pattern (or one side for all).",
                role="patterns",
            )
        if att.sigma_t is not None:
            return
        if m < 8:
            raise InputProblem(
                f"attenuation.sigma_t is null (estimate it) but there are only {m} patterns; "
                "estimating it holds a quarter of them out, which needs at least 8. Give sigma_t.",
                role="patterns",
            )
        used = [sides] if isinstance(sides, str) else sorted(set(sides))
        if len(used) == 1:
            raise InputProblem(
                f"attenuation.sigma_t cannot be estimated from this capture: every pattern is "
                f"projected from the {used[0]}, and then a denser medium explains the images as "
                "well as the true one. Project some of the patterns from the opposite side "
                f"({OPPOSITE[used[0]]}) in the same capture and list each pattern's side in "
                "attenuation.projector_from, or give sigma_t (a calibration of the medium).",
                role="patterns",
            )
        if len(used) != 2 or OPPOSITE[used[0]] != used[1]:
            raise InputProblem(
                "attenuation.sigma_t can be estimated only from patterns projected from two "
                f"opposite sides (left and right, or top and bottom); these come from "
                f"{', '.join(used)}. Give sigma_t for such a capture.",
                role="patterns",
            )

    def check_values(self, inputs: dict[str, np.ndarray]) -> None:
        patterns = np.asarray(inputs["patterns"])
        if patterns.min() < 0:
            index = np.unravel_index(int(np.argmin(patterns)), patterns.shape)
            raise InputProblem(
                f"patterns has {patterns[index]:g} at index {[int(i) for i in index]}; a "
                "projector's light cannot be negative (send 0/1 stripes or intensities >= 0).",
                role="patterns",
            )
        if not patterns.any():
            raise InputProblem(
                "patterns are all zero: no light reaches the medium.", role="patterns"
            )
