"""P2C2: coded exposure at full resolution, then s x s binning by the sensor; the
brightness-constancy operator that ties neighbouring frames along a flow field; and one image
moving at a constant velocity seen through P2C2 (engine.systems.p2c2_translation)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.ndimage import map_coordinates

from engine.operators.base import LinearOperator, array_pytree, register_operator


@array_pytree("mask")
class P2C2(LinearOperator):
    """x (K, T, H, W) -> y (K, H/s, W/s): y_k = bin_s(sum_t mask_t x_{k,t}). A pytree (the mask
    its leaf, snapshots and factor static), so solvers take it as data."""

    def __init__(self, mask, snapshots: int, factor: int) -> None:
        self.mask = jnp.asarray(mask)
        t, h, w = self.mask.shape
        self.factor = factor
        self.dtype = np.dtype(self.mask.dtype)
        self.in_shape = (snapshots, t, h, w)
        self.out_shape = (snapshots, h // factor, w // factor)

    @property
    def frames_per_snapshot(self) -> int:
        return int(self.mask.shape[0])

    def forward(self, x):
        coded = x[:, 0] * self.mask[0]
        for t in range(1, self.mask.shape[0]):
            coded = coded + x[:, t] * self.mask[t]
        k, h, w = coded.shape
        s = self.factor
        return coded.reshape(k, h // s, s, w // s, s).sum(axis=(2, 4))

    def adjoint(self, y):
        s = self.factor
        up = jnp.repeat(jnp.repeat(y, s, axis=1), s, axis=2)
        return up[:, None] * self.mask[None]


@array_pytree("u", "v", "valid", "coords")
class BrightnessConstancy(LinearOperator):
    """x (..., H, W) as one sequence of N frames (all leading axes) -> (N-1, H, W):
    r_n = valid_n * (x_{n+1} sampled at p + flow_n(p) - x_n(p)). Adjoint by JAX's transpose."""

    def __init__(self, shape, u, v, valid) -> None:
        self.in_shape = tuple(shape)
        n = int(np.prod(shape[:-2]))
        h, w = shape[-2], shape[-1]
        self.out_shape = (n - 1, h, w)
        self.u, self.v, self.valid = jnp.asarray(u), jnp.asarray(v), jnp.asarray(valid)
        self.dtype = np.dtype(self.u.dtype)
        rows, cols = jnp.meshgrid(jnp.arange(h), jnp.arange(w), indexing="ij")
        self.coords = (rows[None] + self.v, cols[None] + self.u)

    def forward(self, x):
        frames = x.reshape(-1, *self.in_shape[-2:])

        def sample(frame, r, c):
            return map_coordinates(frame, [r, c], order=1, mode="nearest")

        warped = jax.vmap(sample)(frames[1:], *self.coords)
        return self.valid * (warped - frames[:-1])

    def adjoint(self, y):
        # transposed where it is used (inside a solver's trace the flow arrays are tracers)
        zeros = jnp.zeros(self.in_shape, self.dtype)
        return jax.linear_transpose(self.forward, zeros)(y)[0]


def _tent(positions: jax.Array, size: int) -> jax.Array:
    """(..., m) sample positions -> (..., m, size): the linear-interpolation weight of each
    of `size` pixels for each position (1 - distance, for the two pixels either side)."""
    pixels = jnp.arange(size, dtype=positions.dtype)
    return jnp.maximum(0.0, 1.0 - jnp.abs(pixels - positions[..., None]))


@array_pytree("mask", "keep", "velocity")
class GlobalTranslation(LinearOperator):
    """x0 (H + 2 pad, W + 2 pad) -> y (K, H/s, W/s): sub-frame n is x0 shifted by
    velocity * (n - (N - 1) / 2) (bilinear) and cropped to the sensor, then P2C2; `keep`
    zeroes the measurements that are not fitted (held out, clipped, bad)."""

    def __init__(self, mask, keep, velocity, snapshots: int, factor: int, pad: int) -> None:
        self.mask = jnp.asarray(mask)
        self.keep = jnp.asarray(keep, self.mask.dtype)
        self.velocity = jnp.asarray(velocity, self.mask.dtype)  # (vy, vx), px per sub-frame
        _, h, w = self.mask.shape
        self.snapshots, self.factor, self.pad = snapshots, factor, pad
        self.dtype = np.dtype(self.mask.dtype)
        self.in_shape = (h + 2 * pad, w + 2 * pad)
        self.out_shape = (snapshots, h // factor, w // factor)

    def video(self, x0: jax.Array) -> jax.Array:
        """(K, T, H, W): the sub-frames that x0 moving at the velocity gives. Sub-frame n is
        Sy_n x0 Sx_n^T, Sy_n and Sx_n the bilinear (tent) weights of the rows and columns it
        samples: two small matrix products a sub-frame, whose transposes are matrix products
        too, piecewise linear in the velocity (the same values as cutting shifted windows out
        of x0, compiled 2.6x faster)."""
        t, h, w = self.mask.shape
        n = self.snapshots * t
        times = jnp.arange(n, dtype=self.dtype) - (n - 1) / 2
        shift = -self.velocity[None, :] * times[:, None]  # where sub-frame n samples x0
        rows = _tent(jnp.arange(h, dtype=self.dtype) + self.pad + shift[:, :1], self.in_shape[0])
        cols = _tent(jnp.arange(w, dtype=self.dtype) + self.pad + shift[:, 1:], self.in_shape[1])
        frames = jnp.einsum("nhj,nwj->nhw", jnp.einsum("nhi,ij->nhj", rows, x0), cols)
        return frames.reshape(self.snapshots, t, h, w)

    def forward(self, x0):
        coded = P2C2(self.mask, snapshots=self.snapshots, factor=self.factor).forward(
            self.video(x0)
        )
        return self.keep * coded

    def adjoint(self, y):
        zeros = jnp.zeros(self.in_shape, self.dtype)
        return jax.linear_transpose(self.forward, zeros)(y)[0]


@register_operator("p2c2")
def _sample_p2c2(rng, dtype):
    return P2C2(rng.random((3, 4, 6)).astype(dtype), snapshots=2, factor=2)


@register_operator("brightness_constancy")
def _sample_bc(rng, dtype):
    shape = (1, 3, 5, 6)
    u = rng.uniform(-1, 1, (2, 5, 6)).astype(dtype)
    v = rng.uniform(-1, 1, (2, 5, 6)).astype(dtype)
    valid = (rng.random((2, 5, 6)) > 0.2).astype(dtype)
    return BrightnessConstancy(shape, u, v, valid)


@register_operator("p2c2_global_translation")
def _sample_translation(rng, dtype):
    mask = rng.random((3, 4, 6)).astype(dtype)
    keep = (rng.random((2, 2, 3)) < 0.8).astype(dtype)
    return GlobalTranslation(mask, keep, np.array([0.7, -1.3]), snapshots=2, factor=2, pad=5)
