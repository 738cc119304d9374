"""Single-pixel camera: y_m = <pattern_m, x_t(m)> / sqrt(N), frame t(m) = m // (M / F).

Hadamard patterns are never stored: A x = (Had z)[rows] with z[cols] = x, applied by a fast
Walsh-Hadamard transform in O(N log N). Uploaded or Rademacher patterns are a dense (M, N)
matrix, kept once in the patterns' own dtype. Both are scaled by 1/sqrt(N), so for Hadamard
A A^T = I and one weight means the same at any image size.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from engine.operators.base import LinearOperator, array_pytree, register_operator


def fwht(v: jax.Array) -> jax.Array:
    """Unnormalised Walsh-Hadamard transform along the last axis (Sylvester order:
    (Had v)_i = sum_j (-1)^popcount(i & j) v_j), length a power of two."""
    n = v.shape[-1]
    lead = v.shape[:-1]
    h = 1
    while h < n:
        pairs = v.reshape(*lead, n // (2 * h), 2, h)
        a, b = pairs[..., 0, :], pairs[..., 1, :]
        v = jnp.stack([a + b, a - b], axis=-2).reshape(*lead, n)
        h *= 2
    return v


class _Windows(LinearOperator):
    def _setup(self, m: int, frames: int, shape, dtype) -> None:
        self.frames, self.image_shape = frames, tuple(shape)
        self.n = int(np.prod(shape))
        self.per_window = m // frames
        self.in_shape = tuple(shape) if frames == 1 else (frames, *shape)
        self.out_shape = (m,)
        self.dtype = np.dtype(dtype)
        self.scale = float(1.0 / np.sqrt(self.n))


@array_pytree("rows", "cols", "window")
class HadamardPatterns(_Windows):
    def __init__(self, rows, cols, frames: int, shape, dtype=np.float32) -> None:
        self._setup(len(rows), frames, shape, dtype)
        self.rows = jnp.asarray(rows)
        self.cols = jnp.asarray(cols)
        self.window = jnp.arange(len(rows)) // self.per_window

    def forward(self, x):
        flat = x.reshape(self.frames, self.n)
        z = jnp.zeros_like(flat).at[:, self.cols].set(flat)
        return fwht(z)[self.window, self.rows] * self.scale

    def adjoint(self, y):
        e = jnp.zeros((self.frames, self.n), y.dtype).at[self.window, self.rows].add(y)
        return (fwht(e)[:, self.cols] * self.scale).reshape(self.in_shape)


@array_pytree("patterns")
class DensePatterns(_Windows):
    def __init__(self, patterns, frames: int, dtype=np.float32) -> None:
        patterns = jnp.asarray(patterns)
        self._setup(patterns.shape[0], frames, patterns.shape[1:], dtype)
        self.patterns = patterns.reshape(frames, self.per_window, self.n)

    def forward(self, x):
        flat = x.reshape(self.frames, self.n)
        p = self.patterns.astype(self.dtype)
        return jnp.einsum("fmn,fn->fm", p, flat).reshape(-1) * self.scale

    def adjoint(self, y):
        p = self.patterns.astype(self.dtype)
        back = jnp.einsum("fmn,fm->fn", p, y.reshape(self.frames, self.per_window))
        return (back * self.scale).reshape(self.in_shape)


@array_pytree("low", "codes", "flat_index")
class DualScalePatterns(_Windows):
    """CS-MUVI's dual-scale patterns (api_schemas.systems.single_pixel.DualScaleGenerator)
    without the (M, N) matrix: pattern m is low[m, k] * codes[choice[m, k]] on block k, so
    y_m = sum_k low[m, k] (X_k . codes[choice[m, k]]) with X_k the block's b*b pixels: one small
    product with the 2b^2 codes, then a gather of M * N_L numbers (the adjoint scatters)."""

    def __init__(self, low, codes, choice, block: int, frames: int, shape, dtype=np.float32):
        self._setup(low.shape[0], frames, shape, dtype)
        self.block = block
        self.low = jnp.asarray(low)
        self.codes = jnp.asarray(codes)
        n_low, n_codes = low.shape[1], codes.shape[0]
        window = np.arange(low.shape[0]) // self.per_window
        flat = (window[:, None] * n_low + np.arange(n_low)[None, :]) * n_codes + choice
        self.flat_index = jnp.asarray(flat.astype(np.int32))
        self.grid_shape = (frames, n_low, n_codes)

    def _blocks(self, x):
        b, (h, w) = self.block, self.image_shape
        x = x.reshape(self.frames, h // b, b, w // b, b).transpose(0, 1, 3, 2, 4)
        return x.reshape(self.frames, -1, b * b)

    def _unblocks(self, blocks):
        b, (h, w) = self.block, self.image_shape
        x = blocks.reshape(self.frames, h // b, w // b, b, b).transpose(0, 1, 3, 2, 4)
        return x.reshape(self.in_shape)

    def forward(self, x):
        codes = self.codes.astype(self.dtype)
        per_code = jnp.einsum("fkj,lj->fkl", self._blocks(x), codes).reshape(-1)
        picked = per_code[self.flat_index]
        return jnp.sum(self.low.astype(self.dtype) * picked, axis=1) * self.scale

    def adjoint(self, y):
        weights = (y[:, None] * self.low.astype(self.dtype)).reshape(-1)
        size = int(np.prod(self.grid_shape))
        per_code = jax.ops.segment_sum(weights, self.flat_index.reshape(-1), num_segments=size)
        blocks = jnp.einsum("fkl,lj->fkj", per_code.reshape(self.grid_shape), self.codes)
        return self._unblocks(blocks.astype(self.dtype) * self.scale)


@register_operator("single_pixel_hadamard")
def _sample_hadamard(rng, dtype):
    rows = np.concatenate([[0], 1 + rng.permutation(31)[:11]])
    return HadamardPatterns(rows, rng.permutation(32), frames=2, shape=(4, 8), dtype=dtype)


@register_operator("single_pixel_dual_scale")
def _sample_dual_scale(rng, dtype):
    from api_schemas.systems.single_pixel import (
        DualScaleGenerator,
        dual_scale_parts,
        low_resolution_signs,
    )

    gen = DualScaleGenerator(type="dual_scale", seed=int(rng.integers(1000)), block=2)
    parts = dual_scale_parts(gen, 12, (4, 8))
    low = low_resolution_signs(parts, 12)
    return DualScalePatterns(low, parts["codes"], parts["choice"], 2, 3, (4, 8), dtype)


@register_operator("single_pixel_dense")
def _sample_dense(rng, dtype):
    return DensePatterns(rng.integers(0, 2, size=(6, 3, 5)) * 2 - 1, frames=3, dtype=dtype)
