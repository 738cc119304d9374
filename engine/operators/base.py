"""Linear operators and the one registry that drives the adjointness tests."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np


class LinearOperator(ABC):
    """A matrix-free linear map A: in_shape -> out_shape."""

    in_shape: tuple[int, ...]
    out_shape: tuple[int, ...]
    dtype: np.dtype

    @abstractmethod
    def forward(self, x: jax.Array) -> jax.Array: ...

    @abstractmethod
    def adjoint(self, y: jax.Array) -> jax.Array: ...

    def norm_squared(self, iterations: int = 50, seed: int = 0) -> float:
        """Power-iteration estimate of ||A||^2 = the largest eigenvalue of A^T A."""
        x = jax.random.normal(jax.random.PRNGKey(seed), self.in_shape, dtype=self.dtype)

        def body(_: int, v: jax.Array) -> jax.Array:
            w = self.adjoint(self.forward(v))
            return w / jnp.maximum(jnp.linalg.norm(w), jnp.finfo(self.dtype).tiny)

        v = jax.lax.fori_loop(0, iterations, body, x / jnp.linalg.norm(x))
        return float(jnp.vdot(v, self.adjoint(self.forward(v))).real)


# name -> factory(rng, dtype) giving a small random instance, for the adjointness tests.
OPERATOR_REGISTRY: dict[str, Callable[[np.random.Generator, np.dtype], LinearOperator]] = {}


def register_operator(name: str):
    def wrap(factory):
        OPERATOR_REGISTRY[name] = factory
        return factory

    return wrap
