"""GAP takes its operator as data: any pytree operator whose A A^T is diagonal works with it
(here pixel inpainting, a dense matrix the solver has never heard of), and one whose A A^T is
not diagonal is refused rather than solved wrongly."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from engine.operators import Diagonal, Matrix
from engine.solvers import gap_tv

SIZE = 32


def _smooth_scene(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    r, c = np.mgrid[0:SIZE, 0:SIZE] / SIZE
    scene = np.zeros((SIZE, SIZE))
    for _ in range(4):
        cy, cx, width = rng.uniform(0.2, 0.8), rng.uniform(0.2, 0.8), rng.uniform(0.1, 0.3)
        scene += rng.uniform(0.3, 1.0) * np.exp(-((r - cy) ** 2 + (c - cx) ** 2) / width**2)
    return scene / scene.max()


def _inpainting(seed: int, kept: float) -> Matrix:
    """A random kept fraction of the pixels, each with its own positive gain: A A^T is the
    diagonal of the squared gains."""
    rng = np.random.default_rng(100 + seed)
    rows = np.flatnonzero(rng.random(SIZE * SIZE) < kept)
    matrix = np.zeros((rows.size, SIZE * SIZE), np.float32)
    matrix[np.arange(rows.size), rows] = rng.uniform(0.5, 2.0, rows.size)
    return Matrix(jnp.asarray(matrix), in_shape=(1, SIZE, SIZE))


def _psnr(x, truth) -> float:
    return float(10 * np.log10(1.0 / np.mean((np.asarray(x).reshape(truth.shape) - truth) ** 2)))


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_gap_tv_inpaints_through_an_operator_it_was_not_written_for(seed) -> None:
    truth = _smooth_scene(seed)
    op = _inpainting(seed, kept=0.3)
    y = op.forward(jnp.asarray(truth[None], jnp.float32))
    x, trace = gap_tv(op, y, 0.05, 5, max_iter=60)
    # the naive reading: each kept pixel divided by its gain, the others zero
    gram = op.forward(op.adjoint(jnp.ones(op.out_shape)))
    naive = op.adjoint(y / gram)
    assert _psnr(x, truth) > _psnr(naive, truth) + 15.0, (seed, _psnr(x, truth))
    assert trace.solver == "gap_accelerated"
    # the kept pixels are honoured: the projection is exact there
    assert float(jnp.linalg.norm(op.forward(x) - y) / jnp.linalg.norm(y)) < 0.01


def test_gap_refuses_an_operator_whose_gram_is_not_diagonal() -> None:
    rng = np.random.default_rng(0)
    gaussian = rng.standard_normal((200, SIZE * SIZE))
    dense = Matrix(jnp.asarray(gaussian, jnp.float32), (1, SIZE, SIZE))
    y = dense.forward(jnp.ones((1, SIZE, SIZE)))
    with pytest.raises(ValueError, match="A A\\^T is diagonal; Matrix's is not"):
        gap_tv(dense, y, 0.05, 5, max_iter=5)


def test_matrix_and_diagonal_are_pytrees() -> None:
    rng = np.random.default_rng(1)
    for op in (
        Matrix(jnp.asarray(rng.random((5, 12)), jnp.float32), (3, 4)),
        Diagonal(jnp.asarray(rng.random((3, 4)), jnp.float32)),
    ):
        leaves, treedef = jax.tree_util.tree_flatten(op)
        again = jax.tree_util.tree_unflatten(treedef, leaves)
        assert type(again) is type(op) and again.in_shape == op.in_shape
        x = jnp.asarray(rng.random(op.in_shape), jnp.float32)
        np.testing.assert_allclose(jax.jit(lambda o, v: o.forward(v))(op, x), op.forward(x))
