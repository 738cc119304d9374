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
        travel = np.abs(np.asarray(velocity, np.float64)) * (snapshots * mask.shape[0] - 1) / 2
        if np.any(travel > pad - 1):
            raise ValueError(
                f"a velocity of {np.asarray(velocity).tolist()} px a sub-frame travels "
                f"{float(travel.max()):.3g} px from the middle sub-frame, past the canvas's "
                f"margin of {pad} px less one for the interpolation"
            )

    def _windows(self) -> tuple[jax.Array, jax.Array]:
        """Where each sub-frame n samples the canvas: the top-left canvas pixel of its
        (H + 1, W + 1) window (N, 2) and the bilinear fraction past it (N, 2)."""
        n = self.snapshots * self.mask.shape[0]
        times = jnp.arange(n, dtype=self.dtype) - (n - 1) / 2
        corner = self.pad - self.velocity[None, :] * times[:, None]
        base = jnp.floor(corner)
        return base.astype(jnp.int32), corner - base

    def video(self, x0: jax.Array) -> jax.Array:
        """(K, T, H, W): the sub-frames that x0 moving at the velocity gives, each a window
        cut out of the canvas and interpolated bilinearly (10x faster than the two tent-matrix
        products a sub-frame that this replaced, at the same values to float round-off)."""
        t, h, w = self.mask.shape
        base, frac = self._windows()

        def sample(at: jax.Array, f: jax.Array) -> jax.Array:
            window = jax.lax.dynamic_slice(x0, (at[0], at[1]), (h + 1, w + 1))
            rows = (1 - f[0]) * window[:-1] + f[0] * window[1:]
            return (1 - f[1]) * rows[:, :-1] + f[1] * rows[:, 1:]

        return jax.vmap(sample)(base, frac).reshape(self.snapshots, t, h, w)

    def forward(self, x0):
        # the sub-frames summed by one reduction, not P2C2's chain of adds: XLA fused that
        # chain into the adjoint's taps and recomputed it for each (A^T A 6x slower at s = 1)
        _, h, w = self.mask.shape
        s = self.factor
        coded = jnp.sum(self.video(x0) * self.mask, axis=1)
        return self.keep * coded.reshape(self.snapshots, h // s, s, w // s, s).sum(axis=(2, 4))

    def adjoint(self, y):
        _, h, w = self.mask.shape
        s = self.factor
        up = jnp.repeat(jnp.repeat(self.keep * y, s, axis=1), s, axis=2)
        frames = (up[:, None] * self.mask).reshape(-1, h, w)
        base, frac = self._windows()
        fy, fx = frac[:, 0, None, None], frac[:, 1, None, None]
        # the transpose of video's two interpolations, then each window added back in place
        rows = jnp.pad((1 - fx) * frames, ((0, 0), (0, 0), (0, 1))) + jnp.pad(
            fx * frames, ((0, 0), (0, 0), (1, 0))
        )
        windows = jnp.pad((1 - fy) * rows, ((0, 0), (0, 1), (0, 0))) + jnp.pad(
            fy * rows, ((0, 0), (1, 0), (0, 0))
        )

        def add_window(i, canvas):
            at = (base[i, 0], base[i, 1])
            here = jax.lax.dynamic_slice(canvas, at, (h + 1, w + 1))
            return jax.lax.dynamic_update_slice(canvas, here + windows[i], at)

        zeros = jnp.zeros(self.in_shape, self.dtype)
        return jax.lax.fori_loop(0, frames.shape[0], add_window, zeros)


@array_pytree("channels", "basis")
class ColourTranslation(LinearOperator):
    """A Bayer sensor's GlobalTranslation: one colour image moving at `velocity` -> y (1, H, W),
    each pixel coding the colour its filter passes (colours (H, W): 0 R, 1 G, 2 B); the sum
    over colours of GlobalTranslation at factor 1 under the code masked to that colour's
    pixels. Its unknown x0 (3, H + 2 pad, W + 2 pad) is the image on `basis` (3 x 3,
    rows the coordinates: RGB = basis^T x0), so that a penalty on each of x0's channels alone
    can couple the colours (engine.colour.scaled_opponent)."""

    def __init__(self, mask, colours, keep, velocity, pad: int, basis) -> None:
        dtype = jnp.asarray(mask).dtype
        planes = [jnp.asarray(np.asarray(colours) == c, dtype) for c in range(3)]
        self.channels = [
            GlobalTranslation(jnp.asarray(mask) * plane, keep, velocity, 1, 1, pad)
            for plane in planes
        ]
        self.basis = jnp.asarray(basis, dtype)
        first = self.channels[0]
        self.in_shape = (3, *first.in_shape)
        self.out_shape, self.dtype = first.out_shape, first.dtype

    @property
    def keep(self) -> jax.Array:
        return self.channels[0].keep

    def _rgb(self, x0: jax.Array) -> jax.Array:
        return jnp.einsum("oc,ohw->chw", self.basis, x0)

    def video(self, x0: jax.Array) -> jax.Array:
        """(1, T, H, W, 3): the RGB sub-frames x0 moving at the velocity gives."""
        rgb = self._rgb(x0)
        return jnp.stack([op.video(rgb[c]) for c, op in enumerate(self.channels)], axis=-1)

    def forward(self, x0):
        rgb = self._rgb(x0)
        return sum(op.forward(rgb[c]) for c, op in enumerate(self.channels))

    def adjoint(self, y):
        rgb = jnp.stack([op.adjoint(y) for op in self.channels])
        return jnp.einsum("oc,chw->ohw", self.basis, rgb)


@register_operator("p2c2")
def _sample_p2c2(rng, dtype):
    return P2C2(rng.random((3, 4, 6)).astype(dtype), snapshots=2, factor=2)


@register_operator("colour_translation")
def _sample_colour_translation(rng, dtype):
    mask = rng.random((3, 4, 6)).astype(dtype)
    keep = (rng.random((1, 4, 6)) > 0.2).astype(dtype)
    colours = np.tile(np.array([[0, 1], [1, 2]]), (2, 3))
    basis = rng.standard_normal((3, 3)).astype(dtype)
    return ColourTranslation(mask, colours, keep, np.array([0.4, -0.7]), 3, basis)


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
