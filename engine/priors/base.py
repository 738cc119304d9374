"""Priors (regularisers) with their proximal maps.

A prior has `value(x)` (its weight included) and `prox(x, step)` = argmin_u step * value(u) +
||u - x||^2 / 2. Indicator priors (nonnegativity, box, support) have value 0 on their set and
inf off it.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import jax
import jax.numpy as jnp

from engine.operators.base import Identity, LinearOperator, array_pytree
from engine.operators.transforms import DCT, Wavelet


class Prior(ABC):
    @abstractmethod
    def value(self, x: jax.Array) -> jax.Array: ...

    @abstractmethod
    def prox(self, x: jax.Array, step: float | jax.Array) -> jax.Array: ...

    def __add__(self, other: Prior) -> SumOfPriors:
        mine = self.priors if isinstance(self, SumOfPriors) else [self]
        theirs = other.priors if isinstance(other, SumOfPriors) else [other]
        return SumOfPriors([*mine, *theirs])


def soft_threshold(v: jax.Array, threshold) -> jax.Array:
    return jnp.sign(v) * jnp.maximum(jnp.abs(v) - threshold, 0.0)


@array_pytree("transform")  # the weight static: a solver's compiled loop is keyed on it
class L1(Prior):
    """weight * ||W x||_1 for an orthonormal W (identity, DCT, wavelet): prox = W^T soft(W x)."""

    def __init__(self, weight: float, transform: LinearOperator | None = None) -> None:
        if transform is not None and not isinstance(transform, Identity | DCT | Wavelet):
            raise ValueError("L1's closed-form prox needs an orthonormal transform")
        self.weight = weight
        self.transform = transform

    def _w(self, x):
        return x if self.transform is None else self.transform.forward(x)

    def _wt(self, c):
        return c if self.transform is None else self.transform.adjoint(c)

    def value(self, x):
        return self.weight * jnp.sum(jnp.abs(self._w(x)))

    def prox(self, x, step):
        return self._wt(soft_threshold(self._w(x), step * self.weight))


class NonNegative(Prior):
    def value(self, x):
        return jnp.where(jnp.all(x >= 0), 0.0, jnp.inf)

    def prox(self, x, step):
        return jnp.maximum(x, 0.0)


class Box(Prior):
    def __init__(self, lower: float, upper: float) -> None:
        if lower > upper:
            raise ValueError("box lower bound above its upper bound")
        self.lower, self.upper = lower, upper

    def value(self, x):
        inside = jnp.all((x >= self.lower) & (x <= self.upper))
        return jnp.where(inside, 0.0, jnp.inf)

    def prox(self, x, step):
        return jnp.clip(x, self.lower, self.upper)


class Support(Prior):
    """Restriction to a given support: x must be zero wherever `support` is False."""

    def __init__(self, support) -> None:
        self.support = jnp.asarray(support, dtype=bool)

    def value(self, x):
        return jnp.where(jnp.all(jnp.where(self.support, True, x == 0)), 0.0, jnp.inf)

    def prox(self, x, step):
        return jnp.where(self.support, x, jnp.zeros_like(x))


class SumOfPriors(Prior):
    """f_1 + ... + f_n, its prox by the parallel Dykstra-like algorithm (Combettes & Pesquet),
    which converges to the prox of the sum from the proxes of the parts."""

    def __init__(self, priors: Sequence[Prior], iterations: int = 200) -> None:
        if len(priors) < 2:
            raise ValueError("a sum needs at least two priors")
        self.priors = list(priors)
        self.iterations = iterations

    def value(self, x):
        return sum(p.value(x) for p in self.priors)

    def prox(self, x, step):
        n = len(self.priors)

        def body(_, carry):
            _, zs = carry
            ps = [p.prox(z, step * n) for p, z in zip(self.priors, zs, strict=True)]
            u_new = sum(ps) / n
            zs = [u_new + z - p for z, p in zip(zs, ps, strict=True)]
            return u_new, zs

        u, _ = jax.lax.fori_loop(0, self.iterations, body, (x, [x] * n))
        # The average is feasible only in the limit; snap the last rounding error onto the sets.
        for p in self.priors:
            if isinstance(p, NonNegative | Box | Support):
                u = p.prox(u, step)
        return u
