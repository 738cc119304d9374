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

from engine.operators.base import LinearOperator, register_operator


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


@register_operator("single_pixel_hadamard")
def _sample_hadamard(rng, dtype):
    rows = np.concatenate([[0], 1 + rng.permutation(31)[:11]])
    return HadamardPatterns(rows, rng.permutation(32), frames=2, shape=(4, 8), dtype=dtype)


@register_operator("single_pixel_dense")
def _sample_dense(rng, dtype):
    return DensePatterns(rng.integers(0, 2, size=(6, 3, 5)) * 2 - 1, frames=3, dtype=dtype)
