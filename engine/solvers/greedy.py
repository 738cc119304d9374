"""The greedy sparse solvers of the seed tutorial for a dense matrix A (m x n): OMP, CoSaMP and
normalised IHT. Each is a pure function of (A, y) with fixed-size arrays, so it jit-compiles and
vmaps over many right-hand sides (one per pixel or ray)."""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
from jax.scipy.linalg import solve_triangular


@partial(jax.jit, static_argnames=("sparsity",))
def omp(
    a: jax.Array, y: jax.Array, sparsity: int, tol: float = 1e-7
) -> tuple[jax.Array, jax.Array]:
    """Orthogonal matching pursuit with an incremental QR of the chosen columns.

    Stops after `sparsity` atoms or when ||r|| <= tol ||y||; returns (x, atoms used)."""
    m, n = a.shape
    dtype = a.dtype
    y_norm = jnp.linalg.norm(y)

    def cond(carry):
        j, _, _, _, r, _ = carry
        return (j < sparsity) & (jnp.linalg.norm(r) > tol * y_norm)

    def body(carry):
        j, q, rmat, idx, r, chosen = carry
        score = jnp.where(chosen, -1.0, jnp.abs(a.T @ r))
        i = jnp.argmax(score).astype(jnp.int32)
        col = a[:, i]
        h = q.T @ col
        v = col - q @ h
        h2 = q.T @ v  # re-orthogonalise once: classical Gram-Schmidt twice is stable
        v = v - q @ h2
        h = h + h2
        norm = jnp.linalg.norm(v)
        v = v / jnp.maximum(norm, jnp.finfo(dtype).tiny)
        q = q.at[:, j].set(v)
        rmat = rmat.at[:, j].set(h.at[j].set(norm))
        r = r - v * jnp.vdot(v, r)
        return j + 1, q, rmat, idx.at[j].set(i), r, chosen.at[i].set(True)

    carry = (
        0,
        jnp.zeros((m, sparsity), dtype),
        jnp.zeros((sparsity, sparsity), dtype),
        jnp.zeros(sparsity, jnp.int32),
        y,
        jnp.zeros(n, bool),
    )
    used, q, rmat, idx, _, _ = jax.lax.while_loop(cond, body, carry)
    active = jnp.arange(sparsity) < used
    rmat = jnp.where(jnp.diag(active), rmat, jnp.where(jnp.eye(sparsity, dtype=bool), 1.0, rmat))
    coef = solve_triangular(rmat, q.T @ y, lower=False) * active
    x = jnp.zeros(n, dtype).at[idx].add(coef)
    return x, used


def _keep_largest(v: jax.Array, k: int) -> jax.Array:
    _, idx = jax.lax.top_k(jnp.abs(v), k)
    return jnp.zeros_like(v).at[idx].set(v[idx])


@partial(jax.jit, static_argnames=("sparsity", "max_iter"))
def cosamp(
    a: jax.Array, y: jax.Array, sparsity: int, max_iter: int = 50, tol: float = 1e-7
) -> tuple[jax.Array, jax.Array]:
    """CoSaMP (Needell & Tropp): merge the 2k strongest proxy entries with the current support,
    least squares on the union, prune to k. Returns (x, iterations)."""
    n = a.shape[1]
    k = sparsity
    width = min(3 * k, n)
    y_norm = jnp.linalg.norm(y)

    def cond(carry):
        it, _, r = carry
        return (it < max_iter) & (jnp.linalg.norm(r) > tol * y_norm)

    def body(carry):
        it, x, r = carry
        _, omega = jax.lax.top_k(jnp.abs(a.T @ r), min(2 * k, n))
        merged = jnp.zeros(n, bool).at[omega].set(True) | (x != 0)
        _, idx = jax.lax.top_k(
            merged.astype(a.dtype) + 1e-3 * jnp.abs(x) / (1 + jnp.max(jnp.abs(x))), width
        )
        cols = a[:, idx] * merged[idx][None, :]
        b = jnp.linalg.lstsq(cols, y)[0] * merged[idx]
        x_new = _keep_largest(jnp.zeros(n, a.dtype).at[idx].set(b), k)
        return it + 1, x_new, y - a @ x_new

    it, x, _ = jax.lax.while_loop(cond, body, (0, jnp.zeros(n, a.dtype), y))
    return x, it


@partial(jax.jit, static_argnames=("sparsity", "max_iter"))
def iht(
    a: jax.Array, y: jax.Array, sparsity: int, max_iter: int = 300, tol: float = 1e-7
) -> tuple[jax.Array, jax.Array]:
    """Normalised iterative hard thresholding (Blumensath & Davies 2010): the step is the exact
    line-search step on the current support, shortened when the support changes so the
    iteration stays stable. No hand-set step size. Returns (x, iterations)."""
    n = a.shape[1]
    k = sparsity
    tiny = jnp.finfo(a.dtype).tiny
    y_norm = jnp.linalg.norm(y)

    def cond(carry):
        it, _, r = carry
        return (it < max_iter) & (jnp.linalg.norm(r) > tol * y_norm)

    def body(carry):
        it, x, r = carry
        g = a.T @ r
        support = jnp.where(
            jnp.any(x != 0), x != 0, jnp.abs(g) >= jax.lax.top_k(jnp.abs(g), k)[0][-1]
        )
        gs = g * support
        mu = jnp.vdot(gs, gs) / jnp.maximum(jnp.vdot(a @ gs, a @ gs), tiny)
        x_new = _keep_largest(x + mu * g, k)
        changed = jnp.any((x_new != 0) != support)
        delta = x_new - x
        mu_max = 0.99 * jnp.vdot(delta, delta) / jnp.maximum(jnp.vdot(a @ delta, a @ delta), tiny)
        mu = jnp.where(changed & (mu > mu_max), mu_max, mu)
        x_new = _keep_largest(x + mu * g, k)
        return it + 1, x_new, y - a @ x_new

    it, x, _ = jax.lax.while_loop(cond, body, (0, jnp.zeros(n, a.dtype), y))
    return x, it
