"""single_pixel descriptor: one photodiode behind a micro-mirror array (images; video windows)."""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field

from api_schemas.errors import InputProblem
from api_schemas.model_base import Shape, Strict, check_truth, honouring


class PatternsGenerator(Strict):
    """Patterns anyone can reproduce exactly, with rng = numpy.random.default_rng(seed), N = H*W:
    - rademacher: rng.integers(0, 2, size=(M, H, W)) * 2 - 1;
    - hadamard_scrambled (N a power of two): rows = numpy.concatenate([[0], 1 +
      rng.permutation(N - 1)[:M - 1]]), then cols = rng.permutation(N); pattern m is
      Had[rows[m], cols].reshape(H, W), Had[i, j] = (-1)**popcount(i & j) (Sylvester order)."""

    type: Literal["rademacher", "hadamard_scrambled"]
    seed: Annotated[int, Field(ge=0)]


class DualScaleGenerator(Strict):
    """CS-MUVI's dual-scale patterns: a low-resolution scrambled Hadamard pattern on b x b
    blocks, times a fine +-1 code inside each block whose sum is fixed, so that every pattern
    is +-1, any N_L consecutive patterns see the low-resolution image through an orthogonal
    matrix, and the fine codes still carry the detail. With N_L = (H/b)(W/b) a power of two,
    b even, rng = numpy.random.default_rng(seed), drawn in this order:
    - rows = rng.permutation(N_L), cols = rng.permutation(N_L);
    - codes = numpy.ones((2*b*b, b*b), int); for l in range(2*b*b):
      codes[l, rng.permutation(b*b)[:b*b // 4]] = -1  (every code sums to b*b/2);
    - choice = rng.integers(0, 2*b*b, size=(M, N_L));
    - low-resolution pixel k = i*(W/b) + j of the (H/b, W/b) grid; pattern m is
      pattern[m, i*b + r, j*b + c] = Had[rows[m % N_L], cols[k]] * codes[choice[m, k], r*b + c],
      Had the Sylvester Hadamard matrix of order N_L.
    So measurement m ~ (b*b/2) <Had[rows[m % N_L], cols], block means>, plus the fine part."""

    type: Literal["dual_scale"]
    seed: Annotated[int, Field(ge=0)]
    block: Annotated[int, Field(ge=2)]


def dual_scale_parts(gen: DualScaleGenerator, m: int, shape) -> dict[str, np.ndarray]:
    """rows, cols, codes (2b^2, b^2) and choice (M, N_L) of the definition above."""
    b = gen.block
    n_low = (shape[0] // b) * (shape[1] // b)
    rng = np.random.default_rng(gen.seed)
    rows = rng.permutation(n_low)
    cols = rng.permutation(n_low)
    codes = np.ones((2 * b * b, b * b), np.int8)
    for code in codes:
        code[rng.permutation(b * b)[: b * b // 4]] = -1
    choice = rng.integers(0, 2 * b * b, size=(m, n_low))
    return {"rows": rows, "cols": cols, "codes": codes, "choice": choice.astype(np.int32)}


def low_resolution_signs(parts: dict[str, np.ndarray], m: int) -> np.ndarray:
    """(M, N_L) int8: Had[rows[m % N_L], cols[k]] = (-1)**popcount(rows & cols)."""
    rows, cols = parts["rows"], parts["cols"]
    r = rows[np.arange(m) % len(rows)]
    bits = np.bitwise_and(r[:, None], cols[None, :]).astype(np.uint32)
    parity = np.zeros(bits.shape, np.uint8)
    while np.any(bits):
        parity ^= (bits & 1).astype(np.uint8)
        bits >>= 1
    return (1 - 2 * parity.astype(np.int8)).astype(np.int8)


def dual_scale_patterns(gen: DualScaleGenerator, m: int, shape) -> np.ndarray:
    """The explicit (M, H, W) int8 patterns (for checking and uploading; M*H*W bytes)."""
    b, (h, w) = gen.block, shape
    parts = dual_scale_parts(gen, m, shape)
    low = low_resolution_signs(parts, m).reshape(m, h // b, 1, w // b, 1)
    fine = parts["codes"][parts["choice"]].reshape(m, h // b, w // b, b, b).transpose(0, 1, 3, 2, 4)
    return (low * fine).reshape(m, h, w).astype(np.int8)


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

    model_config = honouring("max_iter", "tol", "time_budget_s", "weight", "data_scale")

    system: Literal["single_pixel"] = "single_pixel"
    image_shape: tuple[Annotated[int, Field(ge=1)], Annotated[int, Field(ge=1)]]
    frames: Annotated[int, Field(ge=1)] = 1
    patterns_generator: (
        Annotated[PatternsGenerator | DualScaleGenerator, Field(discriminator="type")] | None
    ) = None
    prior: Literal["tv", "wavelet"] = "tv"
    # video (frames > 1): "flow" is CS-MUVI (previews, optical flow, flow-coupled recovery) and
    # needs dual_scale patterns; "independent" recovers each window alone; auto picks flow
    # when it can.
    video: Literal["auto", "flow", "independent"] = "auto"

    required_roles: ClassVar[tuple[str, ...]] = ("measurements",)
    optional_roles: ClassVar[tuple[str, ...]] = ("patterns", "ground_truth")
    # each role's canonical axis order, one per accepted rank (api_schemas.layout)
    role_axes: ClassVar[dict[str, tuple[str, ...]]] = {
        "measurements": ("M",),
        "patterns": ("MHW",),
        "ground_truth": ("HW", "FHW"),
    }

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
        elif self.patterns_generator.type == "dual_scale":
            self._check_dual_scale(m, h, w)
        if (
            self.video == "flow"
            and self.frames > 1
            and (self.patterns_generator is None or self.patterns_generator.type != "dual_scale")
        ):
            raise InputProblem(
                "video: flow (CS-MUVI) needs patterns_generator dual_scale: its previews come "
                "from the low-resolution Hadamard part of the patterns."
            )
        if m % self.frames:
            raise InputProblem(
                f"frames F = {self.frames} does not divide the {m} measurements; the "
                "measurements are split into F equal consecutive windows.",
                role="measurements",
            )
        result = (h, w) if self.frames == 1 else (self.frames, h, w)
        return check_truth(shapes, result, "(H, W)" if self.frames == 1 else "(F, H, W)")

    def _check_dual_scale(self, m: int, h: int, w: int) -> None:
        b = self.patterns_generator.block
        if b % 2 or h % b or w % b:
            raise InputProblem(
                f"dual_scale block b = {b} must be even and divide the image {h}x{w}."
            )
        n_low = (h // b) * (w // b)
        if n_low & (n_low - 1):
            raise InputProblem(
                f"dual_scale needs N_L = (H/b)(W/b) a power of two; ({h}/{b})({w}/{b}) = "
                f"{n_low} is not."
            )
        if m < n_low:
            raise InputProblem(
                f"{m} measurements but dual_scale block {b} has N_L = {n_low} low-resolution "
                "pixels: a preview needs N_L consecutive measurements."
            )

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
