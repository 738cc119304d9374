"""Flexible-voxel sampling: pixel (r, c) of frame f records sub-interval
order[r % b, c % b] of that frame, so y[f, r, c] = x[f*K + order[r % b, c % b], r, c]."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from engine.operators.base import LinearOperator, array_pytree, register_operator


def multiresolution_order(block: int) -> np.ndarray:
    """The recursive ordered-dither (Bayer) matrix: for every temporal factor r dividing b*b,
    the pixels firing in each bin of b*b/r consecutive sub-intervals are spread evenly over the
    block. block must be a power of two."""
    order = np.zeros((1, 1), dtype=np.int64)
    while order.shape[0] < block:
        order = np.block([[4 * order, 4 * order + 2], [4 * order + 3, 4 * order + 1]])
    if order.shape[0] != block:
        raise ValueError(f"block {block} is not a power of two")
    return order


@array_pytree("selector", "subinterval")
class FlexibleVoxelSampling(LinearOperator):
    """A pytree (its arrays the leaves), so GAP takes it as data; A A^T = I."""

    def __init__(self, order: np.ndarray, frames: int, height: int, width: int, dtype=np.float32):
        b = order.shape[0]
        self.block, self.k = b, b * b
        self.frames = frames
        self.frames_per_snapshot = self.k  # a frame's sub-intervals: one block for 3-D priors
        self.in_shape = (frames * self.k, height, width)
        self.out_shape = (frames, height, width)
        self.dtype = np.dtype(dtype)
        tiled = np.tile(np.asarray(order), (height // b, width // b))
        # one-hot over the K sub-intervals: selector[t, r, c] = 1 where pixel (r, c) fires at t
        self.selector = jnp.asarray(np.arange(self.k)[:, None, None] == tiled[None], self.dtype)
        self.subinterval = jnp.asarray(tiled)

    def forward(self, x: jax.Array) -> jax.Array:
        x = x.reshape(self.frames, self.k, *self.in_shape[1:])
        return jnp.sum(x * self.selector[None], axis=1)

    def adjoint(self, y: jax.Array) -> jax.Array:
        return (y[:, None] * self.selector[None]).reshape(self.in_shape)


@register_operator("flexible_voxels")
def _sample(rng, dtype):
    return FlexibleVoxelSampling(multiresolution_order(2), frames=2, height=4, width=6, dtype=dtype)
