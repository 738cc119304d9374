"""The compressive structured-light image formation (Gu et al. 2008), for the engine and the
simulator alike.

A volume rho (..., D, H, W): slice d is the sheet of medium lit by projector stripe d; camera
pixel (h, w) looks along the depth axis, slice 0 nearest the camera. Pattern k puts light
P[k, d] on slice d, so without attenuation the pixel sees b_k = sum_d P[k, d] rho[d, h, w].

With an extinction coefficient sigma_t (per unit density per voxel), light is lost twice on
the way: from the projector to the voxel, across its slice (entering at the `projector_from`
edge), and from the voxel to the camera, through the slices before it. The optical depth to a
voxel is the density of the voxels passed plus half its own (the midpoint rule), so
    a = exp(-sigma_t (tau_projector + tau_camera)),   b_k = sum_d P[k, d] a rho.
"""

from __future__ import annotations

import jax.numpy as jnp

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


def render(rho, patterns, sigma_t: float = 0.0, projector_from="left"):
    """(..., D, H, W) density, (m, D) patterns -> (..., m, H, W) camera images; projector_from
    one side for every pattern or a list with one side per pattern."""
    if sigma_t == 0:
        return jnp.einsum("kd,...dhw->...khw", patterns, rho)
    sides, index = pattern_sides(projector_from, patterns.shape[0])
    images = jnp.zeros((*rho.shape[:-3], patterns.shape[0], *rho.shape[-2:]), rho.dtype)
    for g, side in enumerate(sides):
        lit = rho * attenuation_factors(rho, sigma_t, side)
        mine = jnp.asarray([i == g for i in index], rho.dtype)[:, None, None]
        images = images + mine * jnp.einsum("kd,...dhw->...khw", patterns, lit)
    return images
