"""The quadratic smoothness penalty of an image: 0.5 ||D x||^2, D the forward differences on
its last two axes, none across the border (the "valid" differences)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from engine.operators.differences import difference, difference_adjoint


def gradient_energy(x: jax.Array) -> jax.Array:
    """0.5 ||D x||^2."""
    return 0.5 * sum(jnp.sum(difference(x, axis, "valid") ** 2) for axis in (-2, -1))


def gradient_energy_gradient(x: jax.Array) -> jax.Array:
    """D^T D x: the gradient of gradient_energy (||D^T D|| <= 8)."""
    return sum(difference_adjoint(difference(x, axis, "valid"), axis, "valid") for axis in (-2, -1))
