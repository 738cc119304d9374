"""cs_lds: compressive measurements of a linear dynamical system -> its video.

1. States: the common measurements Z_c = phi_common [y_1 .. y_T] = (phi_common C) X have rank
   d, so their SVD gives X up to an invertible d x d map: X = S_d V_d^T. `auto` picks d at the
   largest drop of the singular values (log ratio of neighbours).
2. Observation matrix: z_t = phi_t C x_t is linear in C; its d columns share one support in a
   wavelet basis (C = Psi Theta, Theta row-sparse), so C comes from model-based CoSaMP: rows of
   Theta chosen by their norm across the d columns, least squares on the merged support (CG).
3. Frames y_t = C x_t.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from api_schemas import JobSpec
from api_schemas.cs_lds import generate_matrices
from engine.operators.transforms import Wavelet
from engine.solvers.common import cg_fixed
from engine.solvers.driver import ProgressCallback, Trace
from engine.systems.common import SystemOutcome, data_scale

COSAMP_ITERATIONS, CG_STEPS = 15, 30


def choose_state_dim(singular_values: np.ndarray, limit: int) -> tuple[int, str]:
    """The singular values above the noise floor: three times the median of the lower half
    (noise spreads evenly there), and above round-off."""
    s = np.asarray(singular_values, float)
    floor = float(np.median(s[len(s) // 2 :])) if len(s) > 1 else 0.0
    threshold = max(3.0 * floor, 1e-7 * float(s[0]))
    d = int(np.clip(np.count_nonzero(s > threshold), 1, limit))
    return d, (
        f"{d} singular values of the common measurements stand above the noise floor "
        f"(3 x the median of the lower half = {threshold:.3g}; s_{d} = {s[d - 1]:.3g}"
        + (f", s_{d + 1} = {s[d]:.3g})" if d < len(s) else ")")
    )


def _operators(phi_c, phi_i, states, psi, shape):
    """A(Theta) = [phi_t C x_t]_t with C = Psi(Theta), and its adjoint."""
    h, w = shape
    d = states.shape[0]

    def forward(theta):  # (d, H, W) wavelet coefficients of C's columns -> (T, M)
        c = psi.adjoint(theta).reshape(d, h * w)  # rows: C^T
        frames = states.T @ c  # (T, N): y_t = C x_t
        return jnp.concatenate([frames @ phi_c.T, jnp.einsum("tmn,tn->tm", phi_i, frames)], 1)

    def adjoint(r):  # (T, M) -> (d, H, W)
        mc = phi_c.shape[0]
        back = r[:, :mc] @ phi_c + jnp.einsum("tmn,tm->tn", phi_i, r[:, mc:])  # (T, N)
        return psi.forward((states @ back).reshape(d, h, w))

    return forward, adjoint


def cosamp_rows(forward, adjoint, z, shape_theta, k: int, iterations: int, steps: int):
    """Model-based CoSaMP: Theta (d, H, W) with k nonzero rows (pixels of the coefficient
    images) shared by all d columns."""
    d, h, w = shape_theta
    n = h * w

    def row_norms(theta):
        return jnp.sum(theta.reshape(d, n) ** 2, axis=0)

    def masked(mask):
        def apply(theta):
            t = theta * mask
            return adjoint(forward(t)) * mask

        return apply

    @jax.jit
    def one(theta):
        proxy = adjoint(z - forward(theta))
        candidates = jax.lax.top_k(row_norms(proxy), 2 * k)[1]
        support = (row_norms(theta) > 0).astype(z.dtype)
        support = support.at[candidates].set(1.0).reshape(1, h, w)
        rhs = adjoint(z) * support
        solved = cg_fixed(masked(support), rhs, theta * support, steps)
        keep = jax.lax.top_k(row_norms(solved), k)[1]
        mask = jnp.zeros(n, z.dtype).at[keep].set(1.0).reshape(1, h, w)
        pruned = solved * mask
        return pruned, jnp.linalg.norm(z - forward(pruned))

    theta = jnp.zeros(shape_theta, z.dtype)
    history = []
    for _ in range(iterations):
        theta, res = one(theta)
        history.append(float(res))
    return theta, history


def solve(
    spec: JobSpec,
    arrays: dict[str, np.ndarray],
    dtype: np.dtype,
    progress: ProgressCallback | None = None,
) -> SystemOutcome:
    model = spec.model
    z_np = arrays["measurements"].astype(np.float64)
    frames, m = z_np.shape
    h, w = model.frame_shape
    if model.matrices_generator is not None:
        phi_c_np, phi_i_np = generate_matrices(model.matrices_generator, frames, m, (h, w))
        source = f"generated: rademacher, seed {model.matrices_generator.seed}"
    else:
        phi_c_np, phi_i_np = arrays["phi_common"], arrays["phi_innovation"]
        source = "uploaded"
    mc = phi_c_np.shape[0]
    # scale: z / (row norm^2 / N) estimates the scene level; one number for all
    row_energy = float(np.mean(np.sum(phi_c_np.astype(np.float64) ** 2, axis=1)))
    level = np.abs(z_np[:, :mc]) / max(np.sqrt(row_energy), 1e-30)
    scale, scale_reason = data_scale(spec.recon.data_scale, level, np.ones(level.shape, bool))
    z = jnp.asarray(z_np / scale, dtype)
    phi_c = jnp.asarray(phi_c_np, dtype)
    phi_i = jnp.asarray(phi_i_np, dtype)

    t0 = time.perf_counter()
    _, s, vt = np.linalg.svd(np.asarray(z[:, :mc], np.float64).T, full_matrices=False)
    limit = min(mc, frames) - 1
    if model.state_dim == "auto":
        d, d_reason = choose_state_dim(s, limit)
    else:
        d, d_reason = int(model.state_dim), "given"
    states = jnp.asarray(s[:d, None] * vt[:d], dtype)  # (d, T), up to an invertible d x d map
    n = h * w
    # merged support (3k rows) must fit in the frame and in the measurements
    k = model.sparsity or max(1, min(n // 3, (m * frames) // (3 * d)))
    k = min(k, n // 3)
    psi = Wavelet((d, h, w), 2, model.wavelet, dtype=dtype)  # every level: DC is one row
    forward, adjoint = _operators(phi_c, phi_i, states, psi, (h, w))
    theta, history = cosamp_rows(forward, adjoint, z, (d, h, w), k, COSAMP_ITERATIONS, CG_STEPS)
    c = psi.adjoint(theta).reshape(d, n)
    video = np.asarray(states.T @ c).reshape(frames, h, w)
    solve_s = time.perf_counter() - t0
    if progress is not None:
        progress(1.0)

    residual = float(jnp.linalg.norm(z - forward(theta)) / jnp.linalg.norm(z))
    trace = Trace(
        solver="svd_states_then_model_based_cosamp",
        iterations=COSAMP_ITERATIONS,
        stop_reason=f"{COSAMP_ITERATIONS} CoSaMP iterations of {CG_STEPS} CG steps each",
        residual_history=[r / max(float(jnp.linalg.norm(z)), 1e-30) for r in history],
        solve_s=solve_s,
    )
    report_model = {
        "system": "cs_lds",
        "state_dim": d,
        "state_dim_reason": d_reason,
        "singular_values": [float(v) for v in s[: min(len(s), 3 * d + 5)]],
        "common_measurements": mc,
        "innovation_measurements": m - mc,
        "compression": n / m,
        "matrices": source,
        "wavelet": model.wavelet,
        "support_rows": k,
        "support_rule": "given" if model.sparsity else "M*T / (3 d)",
        "data_scale": scale,
        "data_scale_reason": scale_reason,
    }
    return SystemOutcome(
        x=(video * scale).astype(dtype), trace=trace, residual=residual, model=report_model
    )
