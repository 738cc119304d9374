"""Forward differences: the one building block behind every gradient the engine regularises.

`boundary` says what happens at the far edge of an axis of length n:

- "zero": n values, the last one 0 (TV as scikit-image and Chambolle write it);
- "periodic": n values, the last one wraps to the first (a Fourier-diagonal gradient);
- "valid": n - 1 values, only the differences that exist (Neumann ends; the per-ray and
  volume splits of structured light).

`difference` / `difference_adjoint` act along one axis; `FiniteDifference` stacks them over
several axes as a registered linear operator (the zero and periodic parts share the input's
shape and are stacked on a new leading axis; the valid parts differ in shape and are
concatenated flat).
"""

from __future__ import annotations

from typing import Literal, get_args

import jax
import jax.numpy as jnp
import numpy as np

from engine.operators.base import LinearOperator, Shape, array_pytree, register_operator

Boundary = Literal["zero", "periodic", "valid"]
BOUNDARIES: tuple[str, ...] = get_args(Boundary)


def _check(boundary: str) -> None:
    if boundary not in BOUNDARIES:
        raise ValueError(f"boundary {boundary!r} is not one of {', '.join(BOUNDARIES)}")


def _zero_slab(x: jax.Array, axis: int) -> jax.Array:
    shape = list(x.shape)
    shape[axis] = 1
    return jnp.zeros(shape, x.dtype)


def difference(x: jax.Array, axis: int, boundary: Boundary) -> jax.Array:
    """x[i + 1] - x[i] along `axis`, with the far edge as `boundary` says."""
    _check(boundary)
    if boundary == "periodic":
        return jnp.roll(x, -1, axis=axis) - x
    n = x.shape[axis]
    d = jax.lax.slice_in_dim(x, 1, n, axis=axis) - jax.lax.slice_in_dim(x, 0, n - 1, axis=axis)
    if boundary == "valid":
        return d
    return jnp.concatenate([d, _zero_slab(x, axis)], axis=axis)


def difference_adjoint(g: jax.Array, axis: int, boundary: Boundary) -> jax.Array:
    """The adjoint of `difference` (minus the divergence along `axis`)."""
    _check(boundary)
    if boundary == "periodic":
        return jnp.roll(g, 1, axis=axis) - g
    if boundary == "zero":  # the last entry is the zero difference: it takes no part
        g = jax.lax.slice_in_dim(g, 0, g.shape[axis] - 1, axis=axis)
    zero = _zero_slab(g, axis)
    return jnp.concatenate([zero, g], axis=axis) - jnp.concatenate([g, zero], axis=axis)


def difference_norm_sq(n: int, boundary: Boundary) -> float:
    """||D||^2 along one axis of length n, exactly: for zero and valid ends D^T D is the path
    graph's Laplacian, largest eigenvalue 2 - 2 cos(pi (n - 1) / n) (< 4); for periodic ends it
    is the cycle's, 2 - 2 cos(2 pi floor(n / 2) / n) (4 for even n)."""
    _check(boundary)
    if n < 2:
        return 0.0
    if boundary == "periodic":
        return float(2.0 - 2.0 * np.cos(2.0 * np.pi * (n // 2) / n))
    return float(2.0 - 2.0 * np.cos(np.pi * (n - 1) / n))


@array_pytree()
class FiniteDifference(LinearOperator):
    """Forward differences along several axes of one array: the gradient TV measures.

    `ndim` k takes the last k axes (1: along the last axis; 2: per frame; 3: spatio-temporal);
    `axes` names them instead. Output: (len(axes), *shape) for zero and periodic ends, the
    valid differences concatenated flat otherwise (`parts` gives them one per axis)."""

    def __init__(
        self,
        shape: Shape,
        ndim: int | None = None,
        dtype=np.float32,
        *,
        axes: tuple[int, ...] | None = None,
        boundary: Boundary = "zero",
    ) -> None:
        _check(boundary)
        if (ndim is None) == (axes is None):
            raise ValueError("give the number of trailing axes (ndim) or the axes, not both")
        self.in_shape = tuple(shape)
        rank = len(self.in_shape)
        chosen = range(rank - ndim, rank) if axes is None else axes
        self.axes = tuple(a % rank for a in chosen)
        self.boundary = boundary
        self.dtype = np.dtype(dtype)
        parts = []
        for a in self.axes:
            part = list(self.in_shape)
            part[a] -= boundary == "valid"
            parts.append(tuple(part))
        self.part_shapes = tuple(parts)
        if boundary == "valid":
            self.out_shape = (int(sum(np.prod(p) for p in self.part_shapes)),)
        else:
            self.out_shape = (len(self.axes), *self.in_shape)

    def parts(self, x) -> tuple[jax.Array, ...]:
        return tuple(difference(x, a, self.boundary) for a in self.axes)

    def parts_adjoint(self, parts) -> jax.Array:
        total = jnp.zeros(self.in_shape, self.dtype)
        for g, a in zip(parts, self.axes, strict=True):
            total = total + difference_adjoint(g, a, self.boundary)
        return total

    def forward(self, x):
        parts = self.parts(x)
        if self.boundary == "valid":
            return jnp.concatenate([p.ravel() for p in parts])
        return jnp.stack(parts)

    def adjoint(self, y):
        if self.boundary != "valid":
            return self.parts_adjoint(tuple(y[i] for i in range(len(self.axes))))
        parts, start = [], 0
        for shape in self.part_shapes:
            n = int(np.prod(shape))
            parts.append(y[start : start + n].reshape(shape))
            start += n
        return self.parts_adjoint(tuple(parts))

    def exact_norm_sq(self) -> float:
        """||D||^2 without power iteration: D^T D is a Kronecker sum over the axes, so its
        largest eigenvalue is the sum of the axes' own."""
        return float(sum(difference_norm_sq(self.in_shape[a], self.boundary) for a in self.axes))


@register_operator("finite_difference_1d")
def _fd1(rng, dtype):
    return FiniteDifference((3, 9), 1, dtype)


@register_operator("finite_difference_2d")
def _fd2(rng, dtype):
    return FiniteDifference((2, 5, 7), 2, dtype)


@register_operator("finite_difference_3d")
def _fd3(rng, dtype):
    return FiniteDifference((4, 5, 6), 3, dtype)


@register_operator("finite_difference_periodic_2d")
def _fd_periodic(rng, dtype):
    return FiniteDifference((5, 7), 2, dtype, boundary="periodic")


@register_operator("finite_difference_valid_axes")
def _fd_valid(rng, dtype):
    return FiniteDifference((2, 3, 4, 5), dtype=dtype, axes=(0, 1, 2), boundary="valid")
