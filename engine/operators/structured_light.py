"""The compressive structured-light image formation (Gu et al. 2008), for the engine and the
simulator alike.

A volume rho (..., D, H, W): slice d is the sheet of medium lit by projector stripe d; camera
pixel (h, w) looks along the depth axis, slice 0 nearest the camera. Pattern k puts light
P[k, d] on slice d, so without attenuation the pixel sees b_k = sum_d P[k, d] rho[d, h, w].

Patterns (m, D) are stripes: the same code on every camera row. A projector beside the volume
(left or right) casts a 2-D image whose rows land on the camera's rows, so it can give every
row its own code: patterns (m, D, H), P[k, d, h] on slice d of row h. Rays of one row then
share a code and neighbouring rows do not, which is what lets a prior across rows (cs_3d)
resolve what one row's code cannot see (with one code for all rows every ray has the same
null space, and the coupling gains little; see engine.systems.structured_light).

With an extinction coefficient sigma_t (per unit density per voxel), light is lost twice on
the way: from the projector to the voxel, across its slice (entering at the `projector_from`
edge), and from the voxel to the camera, through the slices before it. The optical depth to a
voxel is the density of the voxels passed plus half its own (the midpoint rule), so
    a = exp(-sigma_t (tau_projector + tau_camera)),   b_k = sum_d P[k, d] a rho.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from engine.operators.base import LinearOperator, register_operator

# which axis of (..., D, H, W) the projector's light travels along, and whether it enters at
# the far end of that axis
PROJECTOR_AXES = {
    "left": (-1, False),
    "right": (-1, True),
    "top": (-2, False),
    "bottom": (-2, True),
}


def _optical_depth(rho, axis: int, reverse: bool):
    x = jnp.flip(rho, axis) if reverse else rho
    tau = jnp.cumsum(x, axis=axis) - 0.5 * x
    return jnp.flip(tau, axis) if reverse else tau


def attenuation_factors(rho, sigma_t: float, projector_from: str = "left"):
    """(..., D, H, W) density -> the fraction of light that reaches each voxel and returns."""
    axis, reverse = PROJECTOR_AXES[projector_from]
    tau = _optical_depth(rho, axis, reverse) + _optical_depth(rho, -3, False)
    return jnp.exp(-sigma_t * tau)


def pattern_sides(projector_from, m: int) -> tuple[tuple[str, ...], list[int]]:
    """The distinct sides the m patterns are projected from (in first-use order) and each
    pattern's index among them; projector_from is one side for all or one per pattern."""
    per_pattern = [projector_from] * m if isinstance(projector_from, str) else list(projector_from)
    sides = tuple(dict.fromkeys(per_pattern))
    return sides, [sides.index(side) for side in per_pattern]


def _image(patterns, rho):
    """(m, D) or (m, D, H) patterns, (..., D, H, W) lit density -> (..., m, H, W)."""
    if np.ndim(patterns) == 3:
        return jnp.einsum("kdh,...dhw->...khw", patterns, rho)
    return jnp.einsum("kd,...dhw->...khw", patterns, rho)


def render(rho, patterns, sigma_t: float = 0.0, projector_from="left"):
    """(..., D, H, W) density, (m, D) or per-row (m, D, H) patterns -> (..., m, H, W) camera
    images; projector_from one side for every pattern or a list with one side per pattern."""
    if sigma_t == 0:
        return _image(patterns, rho)
    sides, index = pattern_sides(projector_from, patterns.shape[0])
    images = jnp.zeros((*rho.shape[:-3], patterns.shape[0], *rho.shape[-2:]), rho.dtype)
    for g, side in enumerate(sides):
        lit = rho * attenuation_factors(rho, sigma_t, side)
        mine = jnp.asarray([i == g for i in index], rho.dtype)[:, None, None]
        images = images + mine * _image(patterns, lit)
    return images


class Sided(NamedTuple):
    """Attenuation when the patterns come from several sides: pattern k's light reaches voxel
    d of a ray with factors[..., g, d] for the side g it comes from (sides[g, k] = 1)."""

    factors: jax.Array  # (T, R, G, D)
    sides: jax.Array  # (G, m) one-hot: which side each pattern is projected from


def by_rows(rays, rows: int):
    """(..., R, n) rays of an H x W grid (row-major, R = H W) -> (..., H, W, n)."""
    return rays.reshape(*rays.shape[:-2], rows, rays.shape[-2] // rows, rays.shape[-1])


def code_apply(patterns, x):
    """x @ P^T for every ray: (..., R, D) -> (..., R, m); per-row patterns (m, D, H) give the
    rays of row h (R = H W, row-major) the code P[:, :, h]."""
    if patterns.ndim == 2:
        return x @ patterns.T
    # a matmul batched over rows (twice as fast as the einsum on XLA's CPU backend)
    y = jnp.matmul(by_rows(x, patterns.shape[2]), jnp.transpose(patterns, (2, 1, 0)))
    return y.reshape(*x.shape[:-1], patterns.shape[0])


def code_adjoint(patterns, y):
    """The adjoint of code_apply: (..., R, m) -> (..., R, D)."""
    if patterns.ndim == 2:
        return y @ patterns
    x = jnp.matmul(by_rows(y, patterns.shape[2]), jnp.transpose(patterns, (2, 0, 1)))
    return x.reshape(*y.shape[:-1], patterns.shape[1])


def ray_forward(patterns, attenuation, x):
    """Every camera ray through the patterns: x (..., R, D) -> (..., R, m), with attenuation
    None, factors (..., R, D) or Sided."""
    if isinstance(attenuation, Sided):
        return sum(
            code_apply(patterns, x * attenuation.factors[..., g, :]) * attenuation.sides[g]
            for g in range(attenuation.sides.shape[0])
        )
    if attenuation is not None:
        x = x * attenuation
    return code_apply(patterns, x)


def ray_adjoint(patterns, attenuation, y):
    """The adjoint of ray_forward: (..., R, m) -> (..., R, D)."""
    if isinstance(attenuation, Sided):
        return sum(
            code_adjoint(patterns, y * attenuation.sides[g]) * attenuation.factors[..., g, :]
            for g in range(attenuation.sides.shape[0])
        )
    x = code_adjoint(patterns, y)
    return x if attenuation is None else x * attenuation


class RayPatterns(LinearOperator):
    """The per-ray forward model as an operator: x (T, R, D) -> b (T, R, m)."""

    def __init__(self, patterns, attenuation=None, frames: int = 1, rays: int = 1):
        self.patterns = jnp.asarray(patterns)
        self.attenuation = attenuation
        self.dtype = np.dtype(self.patterns.dtype)
        m, depth = self.patterns.shape[:2]
        self.in_shape, self.out_shape = (frames, rays, depth), (frames, rays, m)

    def forward(self, x):
        return ray_forward(self.patterns, self.attenuation, x)

    def adjoint(self, y):
        return ray_adjoint(self.patterns, self.attenuation, y)


@register_operator("structured_light_rays")
def _sample_rays(rng, dtype):
    return RayPatterns(rng.random((3, 5)).astype(dtype), None, frames=2, rays=4)


@register_operator("structured_light_rays_per_row")
def _sample_per_row(rng, dtype):
    factors = jnp.asarray(rng.uniform(0.2, 1.0, (2, 6, 5)).astype(dtype))
    return RayPatterns(rng.random((3, 5, 2)).astype(dtype), factors, frames=2, rays=6)


@register_operator("structured_light_rays_attenuated")
def _sample_attenuated(rng, dtype):
    factors = jnp.asarray(rng.uniform(0.2, 1.0, (2, 4, 5)).astype(dtype))
    return RayPatterns(rng.random((3, 5)).astype(dtype), factors, frames=2, rays=4)


@register_operator("structured_light_rays_two_sided")
def _sample_two_sided(rng, dtype):
    factors = jnp.asarray(rng.uniform(0.2, 1.0, (2, 4, 2, 5)).astype(dtype))
    sides = jnp.asarray(np.array([[1, 0, 1, 0], [0, 1, 0, 1]], dtype))
    return RayPatterns(rng.random((4, 5)).astype(dtype), Sided(factors, sides), 2, 4)
