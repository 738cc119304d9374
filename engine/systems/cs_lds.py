"""cs_lds: compressive measurements of a linear dynamical system -> its video.

1. States: the common measurements Z_c = phi_common [y_1 .. y_T] = (phi_common C) X have rank
   d, so their SVD gives X up to an invertible d x d map: X = S_d V_d^T. `auto` picks d at the
   largest drop of the singular values (log ratio of neighbours).
2. Observation matrix: z_t = phi_t C x_t is linear in C; its d columns share one support in a
   basis (C = Psi Theta, Theta row-sparse), so C comes from model-based CoSaMP: rows of
   Theta chosen by their norm across the d columns, least squares on the merged support (CG).
   The basis: the 2-D DCT or a wavelet (any depth). `auto` fits each candidate on 80 % of the
   innovation measurements and keeps the one that best predicts the other 20 % (the states
   come from the common measurements, so the held-out rows are a fair test of C alone). With
   only a 2-level db2 wavelet, a C sparse in the DCT came back at 15-17 dB SNR at 20x and one
   of piecewise-constant blocks at 18-22 dB.
3. Frames y_t = C x_t.
"""

from __future__ import annotations

import time
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from api_schemas import JobSpec
from api_schemas.systems.cs_lds import generate_matrices
from engine.operators.cs_lds import lds_adjoint, lds_forward
from engine.operators.transforms import DCT, Wavelet
from engine.solvers.common import cg_fixed, reference_norm, relative_misfit
from engine.solvers.driver import ProgressCallback, Trace
from engine.systems.common import SystemOutcome, data_scale

COSAMP_ITERATIONS, CG_STEPS = 15, 30
HOLD_OUT_EVERY = 5  # auto basis: every fifth innovation row is held out to score a basis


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


def _operators(psi, shape):
    """A(Theta; data) and its adjoint (engine.operators.cs_lds), with the basis and the frame
    shape bound; the matrices and states come as arguments (data), so a compiled step does not
    embed them."""
    return partial(lds_forward, psi, shape), partial(lds_adjoint, psi, shape)


def max_support(shape: tuple[int, int]) -> int:
    """The most rows a support may hold: the merged support (3k rows) must fit in the frame."""
    return max(1, shape[0] * shape[1] // 3)


# The states are padded with zero rows to a multiple of this: their coefficients stay zero
# (the measurements do not see them), and captures whose state dimensions differ by a few
# share one compiled CoSaMP (a new d compiled some 50 ops, 4 of a 5.5 s job).
STATE_BUCKET = 4


def _row_norms(theta):
    return jnp.sum(theta.reshape(theta.shape[0], -1) ** 2, axis=0)


@partial(jax.jit, static_argnames=("shape", "k_max", "steps"))
def _cosamp_iteration(psi, theta, z, data, k, shape, k_max: int, steps: int):
    """One model-based CoSaMP iteration. Module-level, with the basis (a pytree), the data and
    the support size k (traced; k_max, its largest value for this frame shape, is static) as
    arguments, so it compiles once per shape and basis kind, not once per capture."""
    forward, adjoint = _operators(psi, shape)
    h, w = shape
    n = h * w

    def masked(mask):
        return lambda t: adjoint(forward(t * mask, data), data) * mask

    # the k (2k) largest rows: the first of top_k's k_max (2 k_max), which come sorted
    proxy = adjoint(z - forward(theta, data), data)
    candidates = jax.lax.top_k(_row_norms(proxy), 2 * k_max)[1]
    first_2k = (jnp.arange(2 * k_max) < 2 * k).astype(z.dtype)
    support = (_row_norms(theta) > 0).astype(z.dtype)
    support = support.at[candidates].max(first_2k).reshape(1, h, w)
    rhs = adjoint(z, data) * support
    solved = cg_fixed(masked(support), rhs, theta * support, steps)
    keep = jax.lax.top_k(_row_norms(solved), k_max)[1]
    first_k = (jnp.arange(k_max) < k).astype(z.dtype)
    mask = jnp.zeros(n, z.dtype).at[keep].set(first_k).reshape(1, h, w)
    pruned = solved * mask
    return pruned, jnp.linalg.norm(z - forward(pruned, data))


@jax.jit
def _frames(psi, theta, states):
    """The video (T, N) of coefficients theta: y_t = C x_t, C = Psi^T theta. Jitted as one,
    since the wavelet's many small ops would otherwise each compile per shape."""
    return states.T @ psi.adjoint(theta).reshape(theta.shape[0], -1)


@partial(jax.jit, static_argnames=("shape",))
def _relative_residual(psi, theta, z, data, shape):
    return relative_misfit(lds_forward(psi, shape, theta, data), z)


def cosamp_rows(psi, z, data, shape_theta, k: int, iterations: int, steps: int):
    """Model-based CoSaMP: Theta (d, H, W) with k nonzero rows (pixels of the coefficient
    images) shared by all d columns."""
    theta = jnp.zeros(shape_theta, z.dtype)
    shape = shape_theta[1:]
    k_max = max_support(shape)
    if not 1 <= k <= k_max:
        raise ValueError(f"support size {k} outside 1..{k_max} for frames of {shape}")
    history = []
    for _ in range(iterations):
        theta, res = _cosamp_iteration(
            psi, theta, z, data, jnp.asarray(k, jnp.int32), shape, k_max, steps
        )
        history.append(float(res))
    return theta, history


def basis_candidates(model, shape: tuple[int, int]) -> list[tuple[str, str, int | None]]:
    """(name, wavelet family, levels) of every basis the model allows on this frame."""
    h, w = shape
    depth = min(int(np.log2(h & -h)), int(np.log2(w & -w)))
    if model.basis == "dct":
        return [("dct", "", None)]
    if model.basis == "wavelet":
        levels = model.levels or depth
        return [(f"{model.wavelet} wavelet, {levels} levels", model.wavelet, levels)]
    found = [("dct", "", None)]
    for family, levels in ((model.wavelet, depth), ("haar", depth)):
        name = f"{family} wavelet, {levels} levels"
        if 1 <= levels <= depth and name not in [c[0] for c in found]:
            found.append((name, family, levels))
    return found


def _basis(candidate, d: int, shape, dtype):
    name, family, levels = candidate
    h, w = shape
    if name == "dct":
        return DCT((d, h, w), 2, dtype=dtype)
    return Wavelet((d, h, w), 2, family, levels=levels, dtype=dtype)


def _fit(candidate, z, data, d, shape, k):
    psi = _basis(candidate, d, shape, z.dtype)
    theta, history = cosamp_rows(psi, z, data, (d, *shape), k, COSAMP_ITERATIONS, CG_STEPS)
    return psi, theta, history


def choose_basis(candidates, z, data, d, shape, k, mc: int) -> tuple[int, list[float]]:
    """Index of the candidate whose C, fitted without every fifth innovation row, predicts
    those rows best; the relative prediction errors."""
    phi_c, phi_i, states = data
    rows = np.arange(phi_i.shape[1])
    held, kept = (
        rows[rows % HOLD_OUT_EVERY == HOLD_OUT_EVERY - 1],
        rows[rows % HOLD_OUT_EVERY != HOLD_OUT_EVERY - 1],
    )
    z_fit = jnp.concatenate([z[:, :mc], z[:, mc:][:, kept]], axis=1)
    z_held = z[:, mc:][:, held]
    fit_data = (phi_c, phi_i[:, kept], states)
    scores = []
    for candidate in candidates:
        psi, theta, _ = _fit(candidate, z_fit, fit_data, d, shape, k)
        frames = _frames(psi, theta, states)  # (T, N)
        predicted = jnp.einsum("tmn,tn->tm", phi_i[:, held], frames)
        scores.append(float(relative_misfit(predicted, z_held)))
    return int(np.argmin(scores)), scores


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
    # X = V_d^T: orthonormal states (C absorbs S_d). With X = S_d V_d^T the least squares in
    # C had the condition number (s_1 / s_d)^2 (3.6e4 on the DCT texture) and CG's 30 steps
    # stopped at 15-20 dB SNR; whitened, the same CoSaMP reaches 44-50 dB.
    padded = STATE_BUCKET * -(-d // STATE_BUCKET)
    states = np.zeros((padded, frames))
    states[:d] = vt[:d]
    states = jnp.asarray(states, dtype)  # (d padded, T)
    n = h * w
    # merged support (3k rows) must fit in the frame and in the measurements
    k = min(model.sparsity or max(1, (m * frames) // (3 * d)), max_support((h, w)))
    data = (phi_c, phi_i, states)
    candidates = basis_candidates(model, (h, w))
    scores = None
    chosen = 0
    if len(candidates) > 1 and phi_i.shape[1] >= HOLD_OUT_EVERY:
        chosen, scores = choose_basis(candidates, z, data, padded, (h, w), k, mc)
    psi, theta, history = _fit(candidates[chosen], z, data, padded, (h, w), k)
    video = np.asarray(_frames(psi, theta, states)).reshape(frames, h, w)
    solve_s = time.perf_counter() - t0
    if progress is not None:
        progress(1.0)

    residual = float(_relative_residual(psi, theta, z, data, (h, w)))
    trace = Trace(
        solver="svd_states_then_model_based_cosamp",
        iterations=COSAMP_ITERATIONS,
        stop_reason=f"{COSAMP_ITERATIONS} CoSaMP iterations of {CG_STEPS} CG steps each",
        residual_history=[float(r / reference_norm(z)) for r in history],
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
        "basis": candidates[chosen][0],
        "basis_reason": (
            "given"
            if scores is None
            else "best prediction of the held-out innovation measurements (every "
            f"{HOLD_OUT_EVERY}th row, fitted without them)"
        ),
        "basis_scores": None
        if scores is None
        else {c[0]: round(v, 5) for c, v in zip(candidates, scores, strict=True)},
        "support_rows": k,
        "support_rule": "given" if model.sparsity else "M*T / (3 d)",
        "data_scale": scale,
        "data_scale_reason": scale_reason,
    }
    return SystemOutcome(
        x=(video * scale).astype(dtype), trace=trace, residual=residual, model=report_model
    )
