"""cs_lds descriptor (Sankaranarayanan et al.: compressive sensing of linear dynamical systems)."""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field, model_validator

from api_schemas.errors import InputProblem
from api_schemas.model_base import Shape, Strict, check_truth, honouring


class MatricesGenerator(Strict):
    """Seeded +-1 measurement matrices, so a caller need not upload them. With
    rng = numpy.random.default_rng(seed), N = H*W and T the measurements' frames:
    phi_common = rng.integers(0, 2, size=(common, H, W)) * 2 - 1, reshaped (common, N); then,
    from the same rng, phi_innovation = rng.integers(0, 2, size=(T, M - common, H, W)) * 2 - 1,
    reshaped (T, M - common, N)."""

    type: Literal["rademacher"] = "rademacher"
    seed: Annotated[int, Field(ge=0)]
    common: Annotated[int, Field(ge=1)]


def generate_matrices(gen: MatricesGenerator, frames: int, m: int, frame_shape) -> tuple:
    h, w = frame_shape
    rng = np.random.default_rng(gen.seed)
    common = rng.integers(0, 2, size=(gen.common, h, w)) * 2 - 1
    innovation = rng.integers(0, 2, size=(frames, m - gen.common, h, w)) * 2 - 1
    return (
        common.reshape(gen.common, h * w).astype(np.int8),
        innovation.reshape(frames, m - gen.common, h * w).astype(np.int8),
    )


class CsLdsModel(Strict):
    """z_t = [phi_common; phi_innovation_t] y_t, y_t frame t flattened row-major; the video
    follows a linear dynamical system y_t = C x_t with a d-dimensional state."""

    model_config = honouring("data_scale")

    system: Literal["cs_lds"] = "cs_lds"
    frame_shape: tuple[Annotated[int, Field(ge=1)], Annotated[int, Field(ge=1)]]
    state_dim: Annotated[int, Field(ge=1)] | Literal["auto"] = "auto"
    matrices_generator: MatricesGenerator | None = None
    basis: Literal["auto", "wavelet", "dct"] = Field(
        default="auto",
        description="the basis C's columns are row-sparse in: the 2-D DCT, or `wavelet` "
        "(family `wavelet`, `levels` deep); auto: each candidate is fitted on 80 % of the "
        "innovation measurements and the one that best predicts the held-out 20 % is used.",
    )
    wavelet: Literal["haar", "db2", "db3", "db4"] = "db2"
    levels: Annotated[int, Field(ge=1, le=12)] | None = Field(
        default=None,
        description="wavelet levels; null: full depth (as many as the frame's sides halve "
        "evenly). auto tries the `wavelet` family and Haar, both at full depth.",
    )
    sparsity: Annotated[int, Field(ge=1)] | None = Field(
        default=None,
        description="Basis rows of C kept by CoSaMP (shared by its d columns); null: a third "
        "of the measurements per unknown, M*T / (3 d).",
    )

    required_roles: ClassVar[tuple[str, ...]] = ("measurements",)
    optional_roles: ClassVar[tuple[str, ...]] = ("phi_common", "phi_innovation", "ground_truth")
    # each role's canonical axis order, one per accepted rank (api_schemas.layout)
    role_axes: ClassVar[dict[str, tuple[str, ...]]] = {
        "measurements": ("TM",),
        "phi_common": ("MN",),
        "phi_innovation": ("TMN",),
        "ground_truth": ("THW",),
    }

    @model_validator(mode="after")
    def _check_shape(self) -> CsLdsModel:
        h, w = self.frame_shape
        if self.levels is not None and self.basis != "wavelet":
            raise ValueError("levels applies to basis 'wavelet' only; set basis: 'wavelet'")
        if self.basis != "wavelet":  # auto leaves out the wavelets a frame cannot take
            return self
        need = self.levels or 1
        if min(h & -h, w & -w) < 1 << need:
            raise ValueError(
                f"frame_shape {h}x{w}: each side must be divisible by {1 << need} ({need} "
                "wavelet levels); crop the frames, or use basis 'dct'"
            )
        return self

    def result_shape(self, shapes: dict[str, Shape]) -> Shape:
        meas = tuple(shapes["measurements"])
        if len(meas) != 2:
            raise InputProblem(
                f"measurements must be (T, M); got shape {list(meas)}.", role="measurements"
            )
        t, m = meas
        n = self.frame_shape[0] * self.frame_shape[1]
        given = [r for r in ("phi_common", "phi_innovation") if r in shapes]
        if self.matrices_generator is not None:
            if given:
                raise InputProblem(
                    f"{given[0]} was uploaded and matrices_generator is set; give one or the "
                    "other.",
                    role=given[0],
                )
            mc = self.matrices_generator.common
            if mc >= m:
                raise InputProblem(
                    f"matrices_generator.common is {mc} but each frame has only M = {m} "
                    "measurements; the innovation part needs at least one.",
                )
        else:
            if len(given) != 2:
                missing = "phi_innovation" if "phi_common" in shapes else "phi_common"
                raise InputProblem(
                    f"{missing} is missing: upload phi_common (Mc, N) and phi_innovation "
                    "(T, Mi, N), or set model.matrices_generator.",
                    role=missing,
                )
            pc, pi = tuple(shapes["phi_common"]), tuple(shapes["phi_innovation"])
            if len(pc) != 2 or pc[1] != n:
                raise InputProblem(
                    f"phi_common must be (Mc, N) with N = {n} (frame_shape "
                    f"{self.frame_shape[0]}x{self.frame_shape[1]}); got shape {list(pc)}.",
                    role="phi_common",
                )
            if len(pi) != 3 or pi[0] != t or pi[2] != n:
                raise InputProblem(
                    f"phi_innovation must be (T, Mi, N) = ({t}, Mi, {n}); got shape {list(pi)}.",
                    role="phi_innovation",
                )
            if pc[0] + pi[1] != m:
                raise InputProblem(
                    f"phi_common has {pc[0]} rows and phi_innovation {pi[1]}, together "
                    f"{pc[0] + pi[1]}, but each frame has M = {m} measurements.",
                    role="phi_innovation",
                )
            mc = pc[0]
        if self.state_dim != "auto" and self.state_dim > mc:
            raise InputProblem(
                f"state_dim {self.state_dim} is larger than the {mc} common measurements per "
                f"frame, from which the states are estimated; use at most {mc}, or 'auto'."
            )
        if self.state_dim != "auto" and self.state_dim > t:
            raise InputProblem(f"state_dim {self.state_dim} is larger than the {t} frames.")
        return check_truth(shapes, (t, *self.frame_shape), "(T, H, W)")
