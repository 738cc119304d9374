"""Orthonormal sparsifying transforms (DCT, Haar and Daubechies wavelets): adjoint == inverse,
which the priors rely on. (Finite differences for TV: engine.operators.differences.)"""

from __future__ import annotations

import functools
from math import comb

import jax.numpy as jnp
import numpy as np
from jax.scipy.fft import dctn, idctn

from engine.operators.base import LinearOperator, Shape, array_pytree, register_operator


@array_pytree()
class DCT(LinearOperator):
    """Orthonormal type-II DCT over the last `ndim` axes (1-D, 2-D or 3-D)."""

    def __init__(self, shape: Shape, ndim: int, dtype=np.float32) -> None:
        if not 1 <= ndim <= min(3, len(shape)):
            raise ValueError("DCT over 1, 2 or 3 of the trailing axes")
        self.in_shape = self.out_shape = tuple(shape)
        self.axes = tuple(range(len(shape) - ndim, len(shape)))
        self.dtype = np.dtype(dtype)

    def forward(self, x):
        return dctn(x, type=2, axes=self.axes, norm="ortho")

    def adjoint(self, y):
        return idctn(y, type=2, axes=self.axes, norm="ortho")


@functools.cache
def daubechies_lowpass(vanishing_moments: int) -> np.ndarray:
    """The orthonormal Daubechies scaling filter with N vanishing moments (N=1 is Haar), by
    spectral factorisation of the half-band polynomial, minimum phase. Sum = sqrt(2)."""
    n = vanishing_moments
    if n == 1:
        return np.array([1.0, 1.0]) / np.sqrt(2.0)
    # q(y) = sum_k C(N-1+k, k) y^k with y = (2 - z - 1/z) / 4; keep the roots inside |z| < 1.
    q = [comb(n - 1 + k, k) for k in range(n)]
    y_roots = np.roots(q[::-1])
    z_roots = []
    for y in y_roots:
        pair = np.roots([1.0, -(2.0 - 4.0 * y), 1.0])
        z_roots.append(pair[np.argmin(np.abs(pair))])
    h = np.real(np.poly(np.concatenate([-np.ones(n), np.array(z_roots)])))
    return h * (np.sqrt(2.0) / h.sum())


WAVELETS = {"haar": 1, "db2": 2, "db3": 3, "db4": 4}


@functools.cache
def _analysis_matrix(n: int, wavelet: str) -> np.ndarray:
    """One level of the periodised orthonormal DWT of length n: [lowpass rows; highpass rows]."""
    h = daubechies_lowpass(WAVELETS[wavelet])
    g = h[::-1] * (-1.0) ** np.arange(len(h))
    w = np.zeros((n, n))
    for i in range(n // 2):
        for k, (hk, gk) in enumerate(zip(h, g, strict=True)):
            w[i, (2 * i + k) % n] += hk
            w[n // 2 + i, (2 * i + k) % n] += gk
    return w


@array_pytree("matrices")
class Wavelet(LinearOperator):
    """Periodised orthonormal wavelet transform over the last 2 or 3 axes (Mallat pyramid: each
    level transforms the low-pass corner again). Every transformed axis must be divisible by
    2**levels; the per-level matrices are small (n x n per axis) and stored once."""

    def __init__(
        self,
        shape: Shape,
        ndim: int,
        wavelet: str = "haar",
        levels: int | None = None,
        dtype=np.float32,
    ) -> None:
        if ndim not in (1, 2, 3) or ndim > len(shape):
            raise ValueError("wavelets over 1, 2 or 3 trailing axes")
        if wavelet not in WAVELETS:
            raise ValueError(f"unknown wavelet {wavelet!r}; known: {', '.join(WAVELETS)}")
        self.in_shape = self.out_shape = tuple(shape)
        self.dtype = np.dtype(dtype)
        self.axes = tuple(range(len(shape) - ndim, len(shape)))
        sizes = [shape[a] for a in self.axes]
        max_levels = min(int(np.log2(s & -s)) for s in sizes)  # times each size halves evenly
        self.levels = max_levels if levels is None else levels
        if self.levels < 1 or self.levels > max_levels:
            raise ValueError(f"levels must be 1..{max_levels} for axes of sizes {sizes}")
        self.matrices = [
            [jnp.asarray(_analysis_matrix(s >> lev, wavelet), self.dtype) for s in sizes]
            for lev in range(self.levels)
        ]

    def _corner(self, lev: int) -> tuple:
        index = [slice(None)] * len(self.in_shape)
        for a in self.axes:
            index[a] = slice(0, self.in_shape[a] >> lev)
        return tuple(index)

    def _apply(self, block, mats, transpose: bool):
        for a, m in zip(self.axes, mats, strict=True):
            m = m.T if transpose else m
            block = jnp.moveaxis(jnp.tensordot(m, jnp.moveaxis(block, a, 0), axes=1), 0, a)
        return block

    def forward(self, x):
        x = jnp.asarray(x)
        for lev in range(self.levels):
            corner = self._corner(lev)
            x = x.at[corner].set(self._apply(x[corner], self.matrices[lev], False))
        return x

    def adjoint(self, y):
        y = jnp.asarray(y)
        for lev in reversed(range(self.levels)):
            corner = self._corner(lev)
            y = y.at[corner].set(self._apply(y[corner], self.matrices[lev], True))
        return y


@register_operator("dct_1d")
def _dct1(rng, dtype):
    return DCT((3, 10), 1, dtype)


@register_operator("dct_2d")
def _dct2(rng, dtype):
    return DCT((2, 6, 5), 2, dtype)


@register_operator("dct_3d")
def _dct3(rng, dtype):
    return DCT((4, 6, 5), 3, dtype)


@register_operator("wavelet_haar_2d")
def _haar2(rng, dtype):
    return Wavelet((2, 8, 16), 2, "haar", dtype=dtype)


@register_operator("wavelet_db4_2d")
def _db4_2(rng, dtype):
    return Wavelet((16, 32), 2, "db4", dtype=dtype)


@register_operator("wavelet_db2_3d")
def _db2_3(rng, dtype):
    return Wavelet((8, 8, 16), 3, "db2", levels=2, dtype=dtype)
