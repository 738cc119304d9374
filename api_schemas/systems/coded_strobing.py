"""coded_strobing descriptor (Veeraraghavan, Reddy, Raskar: coded strobing photography)."""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from api_schemas.errors import InputProblem
from api_schemas.model_base import Shape, Strict, check_truth, honouring


class CodedStrobingModel(Strict):
    """Frame i integrates slots i*L .. (i+1)*L-1, each weighted by the binary `code`; the scene
    is periodic, so each pixel's slot series is a sum of harmonics of one fundamental."""

    model_config = honouring("data_scale")

    system: Literal["coded_strobing"] = "coded_strobing"
    slots_per_frame: Annotated[int, Field(ge=1, le=100_000)]
    slot_seconds: Annotated[float, Field(gt=0)]
    period_seconds: Annotated[float, Field(gt=0)] | None = Field(
        default=None, description="The scene's period; null: searched in period_range_seconds."
    )
    period_range_seconds: tuple[float, float] | None = Field(
        default=None, description="[min, max] period to search when period_seconds is null."
    )
    max_harmonic: Annotated[int, Field(ge=1, le=1000)] | None = Field(
        default=None,
        description="Highest harmonic modelled; null: every harmonic below the slots' Nyquist "
        "rate (capped so the model has fewer unknowns than frames).",
    )

    required_roles: ClassVar[tuple[str, ...]] = ("measurements", "code")
    optional_roles: ClassVar[tuple[str, ...]] = ("ground_truth",)
    # each role's canonical axis order, one per accepted rank (api_schemas.layout)
    role_axes: ClassVar[dict[str, tuple[str, ...]]] = {
        "measurements": ("FHW", "F"),
        "code": ("T",),
        "ground_truth": ("THW", "T"),
    }

    @model_validator(mode="after")
    def _check_period(self) -> CodedStrobingModel:
        shortest = 2 * self.slot_seconds  # a period must span two slots to be seen at all
        if self.period_seconds is None:
            if self.period_range_seconds is None:
                raise ValueError(
                    "give period_seconds, or period_range_seconds [min, max] to search"
                )
            low, high = self.period_range_seconds
            if not (0 < low < high):
                raise ValueError(
                    f"period_range_seconds [{low:g}, {high:g}] is empty: it needs 0 < min < max"
                )
            if low < shortest:
                raise ValueError(
                    f"period_range_seconds starts at {low:g} s, below two slots "
                    f"({shortest:g} s), the shortest period the slots can resolve"
                )
        elif self.period_seconds < shortest:
            raise ValueError(
                f"period_seconds {self.period_seconds:g} is below two slots ({shortest:g} s), "
                "the shortest period the slots can resolve"
            )
        return self

    def longest_period(self) -> float:
        if self.period_seconds is not None:
            return self.period_seconds
        return self.period_range_seconds[1]

    def result_shape(self, shapes: dict[str, Shape]) -> Shape:
        meas, code = tuple(shapes["measurements"]), tuple(shapes["code"])
        if len(meas) not in (1, 3):
            raise InputProblem(
                f"measurements must be (M, H, W) or (M,); got shape {list(meas)}.",
                role="measurements",
            )
        m, L = meas[0], self.slots_per_frame
        if len(code) != 1 or code[0] != m * L:
            raise InputProblem(
                f"code must be (N,) with N = M*L = {m}*{L} = {m * L} slots (M frames of "
                f"slots_per_frame {L}); got shape {list(code)}.",
                role="code",
            )
        capture = m * L * self.slot_seconds
        if self.longest_period() > capture / 2:
            raise InputProblem(
                f"the longest period asked for, {self.longest_period():g} s, is more than half "
                f"the capture ({m * L} slots = {capture:g} s): at least two periods must be seen."
            )
        return check_truth(shapes, (m * L, *meas[1:]), "(N, H, W)")

    def check_values(self, inputs: dict[str, np.ndarray]) -> None:
        code = inputs["code"]
        if not np.all((code == 0) | (code == 1)):
            bad = int(np.flatnonzero((code != 0) & (code != 1))[0])
            raise InputProblem(
                f"code must be binary (0 or 1 per slot); entry {bad} is {float(code[bad]):g}.",
                role="code",
            )
        if not np.any(code):
            raise InputProblem("code is all zeros: the shutter never opens.", role="code")
