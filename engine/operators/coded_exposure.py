"""Pixel-wise coded exposure: y_k = sum_t mask_t * x_{kT+t} (Hitomi et al.; CACTI)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from engine.operators.base import LinearOperator, array_pytree, register_operator


@array_pytree("mask")
class CodedExposure(LinearOperator):
    """K snapshots, each the mask-weighted sum of T consecutive sub-frames; no normalisation.
    A pytree (the mask its leaf, the snapshot count static), so solvers take it as data."""

    def __init__(self, mask: jax.Array, snapshots: int) -> None:
        self.mask = jnp.asarray(mask)
        self.dtype = np.dtype(self.mask.dtype)
        t, h, w = self.mask.shape
        self.frames_per_snapshot = t
        self.snapshots = snapshots
        self.in_shape = (snapshots * t, h, w)
        self.out_shape = (snapshots, h, w)

    def forward(self, x: jax.Array) -> jax.Array:
        x = x.reshape(self.snapshots, *self.mask.shape)
        # An explicit sum over the (few) sub-frames: XLA's CPU reduction over a short leading
        # axis was 14x slower than this on 8 x 256 x 256, and it is the hot loop of GAP.
        total = x[:, 0] * self.mask[0]
        for t in range(1, self.frames_per_snapshot):
            total = total + x[:, t] * self.mask[t]
        return total

    def adjoint(self, y: jax.Array) -> jax.Array:
        return (y[:, None] * self.mask[None]).reshape(self.in_shape)

    def gram_diagonal(self) -> jax.Array:
        """A A^T is diagonal here: sum_t mask_t^2 at each pixel, shape (H, W)."""
        return sum(self.mask[t] * self.mask[t] for t in range(self.frames_per_snapshot))


@register_operator("coded_exposure")
def _sample(rng: np.random.Generator, dtype: np.dtype) -> CodedExposure:
    mask = rng.random((4, 6, 5)).astype(dtype)
    return CodedExposure(jnp.asarray(mask), snapshots=3)
