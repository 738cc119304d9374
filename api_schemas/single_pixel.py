"""single_pixel descriptor: one photodiode behind a micro-mirror array (images; video windows)."""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field

from api_schemas.errors import InputProblem
from api_schemas.model_base import Shape, Strict, check_truth


class PatternsGenerator(Strict):
    """Patterns anyone can reproduce exactly, with rng = numpy.random.default_rng(seed), N = H*W:
    - rademacher: rng.integers(0, 2, size=(M, H, W)) * 2 - 1;
    - hadamard_scrambled (N a power of two): rows = numpy.concatenate([[0], 1 +
      rng.permutation(N - 1)[:M - 1]]), then cols = rng.permutation(N); pattern m is
      Had[rows[m], cols].reshape(H, W), Had[i, j] = (-1)**popcount(i & j) (Sylvester order)."""

    type: Literal["rademacher", "hadamard_scrambled"]
    seed: Annotated[int, Field(ge=0)]


def hadamard_indices(gen: PatternsGenerator, m: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(gen.seed)
    rows = np.concatenate([[0], 1 + rng.permutation(n - 1)[: m - 1]]).astype(np.int64)
    cols = rng.permutation(n).astype(np.int64)
    return rows, cols


def rademacher_patterns(gen: PatternsGenerator, m: int, shape) -> np.ndarray:
    rng = np.random.default_rng(gen.seed)
    return (rng.integers(0, 2, size=(m, *shape)) * 2 - 1).astype(np.int8)


class SinglePixelModel(Strict):
    """y_m = <pattern_m, x_t(m)>: measurement m sees frame t(m) = m // (M / F)."""

    system: Literal["single_pixel"] = "single_pixel"
    image_shape: tuple[Annotated[int, Field(ge=1)], Annotated[int, Field(ge=1)]]
    frames: Annotated[int, Field(ge=1)] = 1
    patterns_generator: PatternsGenerator | None = None
    prior: Literal["tv", "wavelet"] = "tv"

    required_roles: ClassVar[tuple[str, ...]] = ("measurements",)
    optional_roles: ClassVar[tuple[str, ...]] = ("patterns", "ground_truth")

    def result_shape(self, shapes: dict[str, Shape]) -> Shape:
        meas = tuple(shapes["measurements"])
        h, w = self.image_shape
        n = h * w
        if len(meas) != 1:
            raise InputProblem(
                f"measurements must be (M,), one number per pattern; got shape {list(meas)}.",
                role="measurements",
            )
        m = meas[0]
        if "patterns" in shapes:
            if self.patterns_generator is not None:
                raise InputProblem(
                    "patterns were uploaded and patterns_generator is set; give one or the other.",
                    role="patterns",
                )
            pat = tuple(shapes["patterns"])
            if pat != (m, h, w):
                raise InputProblem(
                    f"patterns must be (M, H, W) = ({m}, {h}, {w}), one per measurement; "
                    f"got shape {list(pat)}.",
                    role="patterns",
                )
        elif self.patterns_generator is None:
            raise InputProblem(
                "patterns is missing: upload patterns (M, H, W) or set model.patterns_generator.",
                role="patterns",
            )
        elif self.patterns_generator.type == "hadamard_scrambled":
            if n & (n - 1):
                raise InputProblem(
                    f"hadamard_scrambled patterns need N = H*W a power of two; {h}x{w} = {n} "
                    "is not."
                )
            if m > n:
                raise InputProblem(
                    f"{m} measurements but only N = {n} distinct Hadamard patterns exist."
                )
        if m % self.frames:
            raise InputProblem(
                f"frames F = {self.frames} does not divide the {m} measurements; the "
                "measurements are split into F equal consecutive windows.",
                role="measurements",
            )
        result = (h, w) if self.frames == 1 else (self.frames, h, w)
        return check_truth(shapes, result, "(H, W)" if self.frames == 1 else "(F, H, W)")

    def check_values(self, inputs: dict[str, np.ndarray]) -> None:
        patterns = inputs.get("patterns")
        if patterns is None:
            return
        values = np.unique(patterns)
        if not (set(values.tolist()) <= {-1, 1} or set(values.tolist()) <= {0, 1}):
            raise InputProblem(
                "patterns must be +-1 or 0/1 (micro-mirror states); found values "
                f"{', '.join(f'{v:g}' for v in values[:5])}.",
                role="patterns",
            )
