"""Linear operators, their algebra, and the one registry that drives the adjointness tests.

An operator is a matrix-free linear map with `forward`, `adjoint`, `in_shape`, `out_shape` and
`dtype`. `A @ B`, `A + B`, `c * A` and `stack([A, B])` build new operators; `norm_squared()` is a
power-iteration estimate of ||A||^2, computed once per operator and cached.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

Shape = tuple[int, ...]


def array_pytree(*leaves: str):
    """Register an operator class as a JAX pytree: the named attributes are its children (arrays,
    or operators, or lists of either), every other public attribute static (so it must be
    hashable: shapes, dtypes, numbers, tuples). A solver then takes the operator as data (no
    solver builds an operator by name) and the compile cache keys on its structure, not its
    values: a new capture under new codes of the same shapes reuses the compiled loop."""

    def register(cls):
        def flatten(op):
            static = tuple(
                sorted((k, v) for k, v in vars(op).items() if k not in leaves and k[0] != "_")
            )
            return tuple(getattr(op, name) for name in leaves), static

        def unflatten(static, children):
            # not through __init__: JAX unflattens with placeholder leaves while it traces
            op = object.__new__(cls)
            op.__dict__.update(static)
            op.__dict__.update(zip(leaves, children, strict=True))
            return op

        jax.tree_util.register_pytree_node(cls, flatten, unflatten)
        return cls

    return register


class LinearOperator(ABC):
    """A matrix-free linear map A: in_shape -> out_shape."""

    in_shape: Shape
    out_shape: Shape
    dtype: np.dtype

    @abstractmethod
    def forward(self, x: jax.Array) -> jax.Array: ...

    @abstractmethod
    def adjoint(self, y: jax.Array) -> jax.Array: ...

    def norm_squared(self, max_iterations: int = 1000, seed: int = 0) -> float:
        """||A||^2 (largest eigenvalue of A^T A) by power iteration; cached per operator."""
        cache = self.__dict__.setdefault("_norm_squared_cache", {})
        if (max_iterations, seed) not in cache:
            cache[(max_iterations, seed)] = power_iteration(self, max_iterations, seed)
        return cache[(max_iterations, seed)]

    def __matmul__(self, other: LinearOperator) -> LinearOperator:
        return Composed(self, other)

    def __add__(self, other: LinearOperator) -> LinearOperator:
        return Summed(self, other)

    def __sub__(self, other: LinearOperator) -> LinearOperator:
        return Summed(self, Scaled(other, -1.0))

    def __rmul__(self, scale: float) -> LinearOperator:
        return Scaled(self, scale)

    @property
    def T(self) -> LinearOperator:
        return Adjoint(self)


def power_iteration(
    op: LinearOperator, max_iterations: int = 1000, seed: int = 0, rtol: float = 1e-6
) -> float:
    """Largest eigenvalue of A^T A: power iteration until the Rayleigh quotient settles.

    An operator that is a pytree of arrays goes through one jitted loop that takes it as an
    argument, compiled once per operator structure and shape (every capture of a kind reuses
    it); any other operator is closed over, which compiles the loop afresh each call."""
    if is_array_pytree(op):
        return float(_power_iteration_jit(op, max_iterations, seed, rtol))
    return float(_power_iteration(op, max_iterations, seed, rtol))


def is_array_pytree(tree) -> bool:
    """Whether every leaf of tree is an array: an operator (or a problem holding operators)
    that a jitted function can take as an argument. A class not registered by array_pytree is
    a leaf itself, and is not."""
    leaves = jax.tree_util.tree_leaves(tree)
    return all(isinstance(leaf, jax.Array | np.ndarray) for leaf in leaves)


def _power_iteration(op: LinearOperator, max_iterations: int, seed: int, rtol: float):
    x = jax.random.normal(jax.random.PRNGKey(seed), op.in_shape, dtype=op.dtype)
    tiny = jnp.finfo(op.dtype).tiny

    def cond(carry):
        i, _, value, previous = carry
        return (i < max_iterations) & (jnp.abs(value - previous) > rtol * jnp.abs(value))

    def body(carry):
        i, v, value, _ = carry
        w = op.adjoint(op.forward(v))
        new_value = jnp.vdot(v, w).real
        return i + 1, w / jnp.maximum(jnp.linalg.norm(w), tiny), new_value, value

    start = (
        0,
        x / jnp.linalg.norm(x),
        jnp.asarray(1.0, x.real.dtype),
        jnp.asarray(0.0, x.real.dtype),
    )
    _, _, value, _ = jax.lax.while_loop(cond, body, start)
    return value


_power_iteration_jit = jax.jit(_power_iteration, static_argnums=(1, 2, 3))


@array_pytree()
class Identity(LinearOperator):
    def __init__(self, shape: Shape, dtype=np.float32) -> None:
        self.in_shape = self.out_shape = tuple(shape)
        self.dtype = np.dtype(dtype)

    def forward(self, x):
        return x

    def adjoint(self, y):
        return y


@array_pytree("diagonal")
class Diagonal(LinearOperator):
    """Elementwise multiplication by a fixed array (a mask, a weight map)."""

    def __init__(self, diagonal) -> None:
        self.diagonal = jnp.asarray(diagonal)
        self.in_shape = self.out_shape = tuple(self.diagonal.shape)
        self.dtype = np.dtype(self.diagonal.dtype)

    def forward(self, x):
        return self.diagonal * x

    def adjoint(self, y):
        return jnp.conj(self.diagonal) * y


@array_pytree("matrix")
class Matrix(LinearOperator):
    """A dense matrix acting on the flattened input; stored once, used where the codes really are
    a dense matrix (single-pixel patterns, structured-light m x D codes)."""

    def __init__(self, matrix, in_shape: Shape | None = None, out_shape: Shape | None = None):
        self.matrix = jnp.asarray(matrix)
        m, n = self.matrix.shape
        self.in_shape = tuple(in_shape) if in_shape else (n,)
        self.out_shape = tuple(out_shape) if out_shape else (m,)
        self.dtype = np.dtype(self.matrix.dtype)

    def forward(self, x):
        return (self.matrix @ x.reshape(-1)).reshape(self.out_shape)

    def adjoint(self, y):
        return (self.matrix.T @ y.reshape(-1)).reshape(self.in_shape)


@array_pytree("outer", "inner")
class Composed(LinearOperator):
    """(A @ B) x = A (B x)."""

    def __init__(self, outer: LinearOperator, inner: LinearOperator) -> None:
        if outer.in_shape != inner.out_shape:
            raise ValueError(f"cannot compose: {outer.in_shape} != {inner.out_shape}")
        self.outer, self.inner = outer, inner
        self.in_shape, self.out_shape = inner.in_shape, outer.out_shape
        self.dtype = np.result_type(outer.dtype, inner.dtype)

    def forward(self, x):
        return self.outer.forward(self.inner.forward(x))

    def adjoint(self, y):
        return self.inner.adjoint(self.outer.adjoint(y))


@array_pytree("a", "b")
class Summed(LinearOperator):
    def __init__(self, a: LinearOperator, b: LinearOperator) -> None:
        if (a.in_shape, a.out_shape) != (b.in_shape, b.out_shape):
            raise ValueError("cannot add operators of different shapes")
        self.a, self.b = a, b
        self.in_shape, self.out_shape = a.in_shape, a.out_shape
        self.dtype = np.result_type(a.dtype, b.dtype)

    def forward(self, x):
        return self.a.forward(x) + self.b.forward(x)

    def adjoint(self, y):
        return self.a.adjoint(y) + self.b.adjoint(y)


@array_pytree("op")
class Scaled(LinearOperator):
    def __init__(self, op: LinearOperator, scale: float) -> None:
        # a Python number stays weakly typed, so scaling never promotes float32 to float64
        self.op, self.scale = op, complex(scale) if isinstance(scale, complex) else float(scale)
        self.in_shape, self.out_shape, self.dtype = op.in_shape, op.out_shape, op.dtype

    def forward(self, x):
        return self.scale * self.op.forward(x)

    def adjoint(self, y):
        return self.scale.conjugate() * self.op.adjoint(y)


@array_pytree("op")
class Adjoint(LinearOperator):
    def __init__(self, op: LinearOperator) -> None:
        self.op = op
        self.in_shape, self.out_shape, self.dtype = op.out_shape, op.in_shape, op.dtype

    def forward(self, x):
        return self.op.adjoint(x)

    def adjoint(self, y):
        return self.op.forward(y)


@array_pytree("ops")
class Stacked(LinearOperator):
    """[A; B; ...] x: the operators' flattened outputs concatenated (shape (sum of sizes,))."""

    def __init__(self, ops: Sequence[LinearOperator]) -> None:
        if len({op.in_shape for op in ops}) != 1:
            raise ValueError("stacked operators must share an input shape")
        self.ops = list(ops)
        self.sizes = tuple(int(np.prod(op.out_shape)) for op in ops)
        self.in_shape = ops[0].in_shape
        self.out_shape = (sum(self.sizes),)
        self.dtype = np.result_type(*[op.dtype for op in ops])

    def forward(self, x):
        return jnp.concatenate([op.forward(x).reshape(-1) for op in self.ops])

    def adjoint(self, y):
        parts = jnp.split(y, np.cumsum(self.sizes)[:-1])
        return sum(
            op.adjoint(p.reshape(op.out_shape)) for op, p in zip(self.ops, parts, strict=True)
        )


def stack(ops: Sequence[LinearOperator]) -> Stacked:
    return Stacked(ops)


# name -> factory(rng, dtype) giving a small random instance, for the adjointness tests.
OPERATOR_REGISTRY: dict[str, Callable[[np.random.Generator, np.dtype], LinearOperator]] = {}


def register_operator(name: str):
    def wrap(factory):
        OPERATOR_REGISTRY[name] = factory
        return factory

    return wrap


@register_operator("identity")
def _identity(rng, dtype):
    return Identity((3, 4), dtype)


@register_operator("diagonal")
def _diagonal(rng, dtype):
    return Diagonal(rng.standard_normal((3, 5)).astype(dtype))


@register_operator("matrix")
def _matrix(rng, dtype):
    return Matrix(rng.standard_normal((6, 12)).astype(dtype), in_shape=(3, 4), out_shape=(2, 3))


@register_operator("composed")
def _composed(rng, dtype):
    a = Matrix(rng.standard_normal((5, 7)).astype(dtype))
    return a @ Diagonal(rng.standard_normal(7).astype(dtype))


@register_operator("sum_scaled_difference")
def _summed(rng, dtype):
    a = Matrix(rng.standard_normal((5, 7)).astype(dtype))
    b = Matrix(rng.standard_normal((5, 7)).astype(dtype))
    return 2.5 * a + b - a


@register_operator("stacked")
def _stacked(rng, dtype):
    return stack([Matrix(rng.standard_normal((4, 6)).astype(dtype)), Identity((6,), dtype)])


@register_operator("adjoint_of_matrix")
def _adjoint(rng, dtype):
    return Matrix(rng.standard_normal((4, 9)).astype(dtype)).T
