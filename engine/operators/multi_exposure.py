"""multi_exposure's forward model: K frames of one image, frame k blurred by a box of length
L_k along the motion direction (engine.deblur solves it; here it is an operator, so it has an
adjointness test like every other)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from engine.operators.base import LinearOperator, register_operator


def frequencies(shape: tuple[int, int], dtype) -> tuple[jax.Array, jax.Array]:
    fy = jnp.fft.fftfreq(shape[0]).astype(dtype)[:, None]
    fx = jnp.fft.fftfreq(shape[1]).astype(dtype)[None, :]
    return fy, fx


def box_otf(shape, lengths: jax.Array, direction_deg, dtype, offsets=None) -> jax.Array:
    """(K, H, W) transfer functions of boxes of the given lengths (px) along the direction
    (degrees counter-clockwise from +x; rows grow downwards); with `offsets` (px along the
    motion) each box's centre is moved by its offset, and the transfer function is complex."""
    centred, along = box_parts(shape, lengths, direction_deg, dtype)
    return centred if offsets is None else shifted_box(centred, along, offsets)


def box_parts(shape, lengths: jax.Array, direction_deg, dtype) -> tuple[jax.Array, jax.Array]:
    """box_otf's centred (K, H, W) transfer functions and the (H, W) frequency along the motion
    that an offset's phase multiplies (shifted_box)."""
    fy, fx = frequencies(shape, dtype)
    theta = jnp.deg2rad(jnp.asarray(direction_deg, dtype))
    along = fx * jnp.cos(theta) - fy * jnp.sin(theta)
    return jnp.sinc(jnp.asarray(lengths, dtype)[..., None, None] * along), along


def shifted_box(centred: jax.Array, along: jax.Array, offsets) -> jax.Array:
    """Centred transfer functions (box_parts) moved by `offsets` px along the motion."""
    phase = -2 * jnp.pi * jnp.asarray(offsets, along.dtype)[..., None, None] * along
    return centred * jnp.exp(1j * phase)


def blur(image: jax.Array, otf: jax.Array) -> jax.Array:
    """The K blurred frames of one image."""
    return jnp.real(jnp.fft.ifft2(jnp.fft.fft2(image)[None] * otf)).astype(image.dtype)


class BoxBlurs(LinearOperator):
    """image (H, W) -> frames (K, H, W), frame k = h_k * image (periodic), given the (K, H, W)
    transfer functions (box_otf). The kernels are real, so the frames are."""

    def __init__(self, otf: jax.Array, dtype) -> None:
        self.otf = otf
        self.dtype = np.dtype(dtype)
        self.in_shape = tuple(otf.shape[1:])
        self.out_shape = tuple(otf.shape)

    def forward(self, x):
        return blur(x, self.otf)

    def adjoint(self, y):
        back = jnp.sum(jnp.conj(self.otf) * jnp.fft.fft2(y), axis=0)
        return jnp.real(jnp.fft.ifft2(back)).astype(y.dtype)


@register_operator("multi_exposure_box_blurs")
def _sample_blurs(rng, dtype):
    otf = box_otf((6, 8), jnp.asarray([1.5, 3.0, 4.5]), 30.0, dtype)
    return BoxBlurs(otf, dtype)


@register_operator("multi_exposure_box_blurs_offset")
def _sample_offset_blurs(rng, dtype):
    otf = box_otf((6, 8), jnp.asarray([2.0, 3.5]), 120.0, dtype, offsets=jnp.asarray([0.0, 1.3]))
    return BoxBlurs(otf, dtype)
