"""Joint deconvolution of K frames blurred by boxes along one motion direction.

A box of length L along direction theta (continuous motion, band-limited) has the transfer
function sinc(L f), f the frequency along the motion in cycles per pixel; it is real and even,
so the frames' joint normal equations are diagonal in the Fourier domain. Nulls sit at f = m/L:
a set of lengths without a common m/L leaves no frequency unseen.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from engine.operators.differences import difference, difference_adjoint
from engine.operators.multi_exposure import blur, frequencies
from engine.solvers.common import x_of
from engine.solvers.driver import ProgressCallback, Trace, run_iterations, stable_kernel


def gradient_symbol(shape, dtype) -> jax.Array:
    """|F(forward differences)|^2 summed over the two axes (periodic)."""
    fy, fx = frequencies(shape, dtype)
    return 4 * jnp.sin(jnp.pi * fy) ** 2 + 4 * jnp.sin(jnp.pi * fx) ** 2


def gram(otf: jax.Array) -> jax.Array:
    """sum_k |H_k|^2: the data term's normal operator, diagonal in Fourier (real)."""
    return jnp.sum(jnp.abs(otf) ** 2, axis=0)


def back_projection(frames: jax.Array, otf: jax.Array) -> jax.Array:
    """sum_k conj(H_k) Y_k in Fourier."""
    return jnp.sum(jnp.conj(otf) * jnp.fft.fft2(frames), axis=0)


def tikhonov(frames: jax.Array, otf: jax.Array, weight) -> jax.Array:
    """argmin_x sum_k ||h_k * x - y_k||^2 + weight ||grad x||^2, exactly."""
    real = frames.dtype
    numerator = back_projection(frames, otf)
    denominator = gram(otf) + weight * gradient_symbol(frames.shape[1:], real)
    denominator = jnp.maximum(denominator, jnp.finfo(real).tiny)
    return jnp.real(jnp.fft.ifft2(numerator / denominator)).astype(real)


@functools.partial(jax.jit, static_argnames="pad")
def joint_residual(frames: jax.Array, otf: jax.Array, weight, pad: int = 0) -> jax.Array:
    """||h_k * x - y_k||^2 summed over frames, x the joint Tikhonov solution; with `pad`, the
    frames were padded by that much and only the inside counts (the padding is not data)."""
    x = tikhonov(frames, otf, weight)
    miss = blur(x, otf) - frames
    if pad:
        miss = miss[:, pad:-pad, pad:-pad]
    return jnp.sum(miss**2)


def pad_frames(frames: jax.Array, pad: int) -> jax.Array:
    """Frames reflected outwards by `pad` px: the scene goes on past the border, so a
    Fourier-exact solve on the padded frames never wraps one border onto the other."""
    return jnp.pad(frames, ((0, 0), (pad, pad), (pad, pad)), mode="reflect")


def _gradient(x):
    return difference(x, 0, "periodic"), difference(x, 1, "periodic")


def _divergence_adjoint(p0, p1):
    """The adjoint of _gradient: -div."""
    return difference_adjoint(p0, 0, "periodic") + difference_adjoint(p1, 1, "periodic")


class TvDeconvolutionState(NamedTuple):
    x: jax.Array
    d0: jax.Array  # the split d = grad x, both directions
    d1: jax.Array
    u0: jax.Array  # their scaled duals
    u1: jax.Array


@functools.cache
def _admm_step():
    @stable_kernel
    def step(state: TvDeconvolutionState, data):
        d0, d1, u0, u1 = state.d0, state.d1, state.u0, state.u1
        rhs_hat, data_gram, grad_symbol, weight, rho = data
        # x: the quadratic in x is diagonal in Fourier
        v_hat = jnp.fft.fft2(_divergence_adjoint(d0 - u0, d1 - u1))
        x_new = jnp.real(jnp.fft.ifft2((rhs_hat + rho * v_hat) / (data_gram + rho * grad_symbol)))
        x_new = x_new.astype(d0.dtype)
        g0, g1 = _gradient(x_new)
        a0, a1 = g0 + u0, g1 + u1
        magnitude = jnp.sqrt(a0 * a0 + a1 * a1)
        shrink = jnp.maximum(1 - (weight / rho) / jnp.maximum(magnitude, 1e-30), 0)
        d0, d1 = shrink * a0, shrink * a1
        u0, u1 = a0 - d0, a1 - d1
        primal = jnp.sqrt(jnp.sum((g0 - d0) ** 2 + (g1 - d1) ** 2))
        scale = jnp.maximum(jnp.sqrt(jnp.sum(g0**2 + g1**2)), 1e-30)
        return TvDeconvolutionState(x_new, d0, d1, u0, u1), primal / scale, jnp.nan

    return step


def tv_deconvolve(
    frames: jax.Array,
    otf: jax.Array,
    weight: float,
    max_iter: int,
    tol: float | None = None,
    time_budget_s: float | None = None,
    progress: ProgressCallback | None = None,
) -> tuple[jax.Array, Trace]:
    """argmin_x 0.5 sum_k ||h_k * x - y_k||^2 + weight TV(x) (isotropic), by ADMM on d = grad x
    with every x-step solved exactly in Fourier. The penalty balances the two quadratics' norms
    (max of sum_k |H_k|^2 over max |grad|^2 = 8); no step is hand-set."""
    dtype = frames.dtype
    shape = frames.shape[1:]
    data_gram = gram(otf).astype(dtype)
    grad_symbol = gradient_symbol(shape, dtype)
    rho = jnp.asarray(float(jnp.max(data_gram)) / 8.0, dtype)
    rhs_hat = back_projection(frames, otf)
    x0 = tikhonov(frames, otf, jnp.asarray(1e-2, dtype))
    zeros = jnp.zeros(shape, dtype)
    g0, g1 = _gradient(x0)
    state = TvDeconvolutionState(x0, g0, g1, zeros, zeros)
    data = (rhs_hat, data_gram, grad_symbol, jnp.asarray(weight, dtype), rho)
    final, trace = run_iterations(
        "admm_tv_fourier",
        _admm_step(),
        x_of,
        state,
        data,
        max_iter=max_iter,
        tol=tol,
        time_budget_s=time_budget_s,
        progress=progress,
        reuse=True,
    )
    trace.step_size = float(rho)
    return final.x, trace


class BoundaryState(NamedTuple):
    x: jax.Array
    v: jax.Array  # the split v_k = h_k * x, every frame
    a: jax.Array  # its scaled dual
    d0: jax.Array  # the split d = grad x, both directions
    d1: jax.Array
    u0: jax.Array
    u1: jax.Array


def inside_mask(shape, inside: int, dtype) -> jax.Array:
    """1 on the frame as recorded, 0 on the `inside` px of padding around it (none: all 1)."""
    if inside <= 0:
        return jnp.ones(shape, dtype)
    return jnp.zeros(shape, dtype).at[inside:-inside, inside:-inside].set(1.0)


@functools.cache
def _boundary_step(prior: str):
    """ADMM for 0.5 sum_k ||M (h_k * x) - y_k||^2 + R(grad x), M the recorded part of the
    padded frame: splits v_k = h_k * x (its step elementwise, M diagonal) and d = grad x (its
    step R's prox), so the x-step stays one Fourier-diagonal solve. R: weight TV ("tv") or
    (weight / 2) ||grad x||^2 ("l2", Tikhonov's)."""

    @stable_kernel
    def step(state: BoundaryState, data):
        x, v, a, d0, d1, u0, u1 = state
        measured, inside, otf, denominator, weight, rho_v, rho_d = data
        rhs = rho_v * jnp.sum(jnp.conj(otf) * jnp.fft.fft2(v - a), axis=0)
        rhs = rhs + rho_d * jnp.fft.fft2(_divergence_adjoint(d0 - u0, d1 - u1))
        x_hat = rhs / denominator
        x = jnp.real(jnp.fft.ifft2(x_hat)).astype(d0.dtype)
        hx = jnp.real(jnp.fft.ifft2(x_hat[None] * otf)).astype(d0.dtype)
        v = (measured + rho_v * (hx + a)) / (inside + rho_v)
        a = a + hx - v
        g0, g1 = _gradient(x)
        b0, b1 = g0 + u0, g1 + u1
        if prior == "tv":
            magnitude = jnp.sqrt(b0 * b0 + b1 * b1)
            shrink = jnp.maximum(1 - (weight / rho_d) / jnp.maximum(magnitude, 1e-30), 0)
        else:
            shrink = rho_d / (rho_d + weight)
        d0, d1 = shrink * b0, shrink * b1
        u0, u1 = b0 - d0, b1 - d1
        primal = jnp.sqrt(jnp.sum((g0 - d0) ** 2 + (g1 - d1) ** 2) + jnp.sum((hx - v) ** 2))
        scale = jnp.maximum(jnp.sqrt(jnp.sum(g0**2 + g1**2) + jnp.sum(hx**2)), 1e-30)
        return BoundaryState(x, v, a, d0, d1, u0, u1), primal / scale, jnp.nan

    return step


def deconvolve_unknown_boundary(
    frames: jax.Array,
    otf: jax.Array,
    weight: float,
    inside: int,
    prior: str,
    max_iter: int,
    x0: jax.Array | None = None,
    tol: float | None = None,
    time_budget_s: float | None = None,
    progress: ProgressCallback | None = None,
) -> tuple[jax.Array, Trace]:
    """The joint deconvolution of padded frames whose outer `inside` px are not data: the scene
    goes on past the recorded border and what lies there is unknown, so only the recorded
    pixels are fitted (the reflected padding the Fourier-exact solves fit is the blur of no
    scene, and its misfit spread inward: on the zoo it held most of the error within 8 px of
    the border). prior "tv": weight TV(x); "l2": Tikhonov's (weight) ||grad x||^2. ADMM
    (_boundary_step); the two penalties balance the quadratics' norms as tv_deconvolve's does
    (rho_v = 1 for the masked data, rho_d = max sum_k |H_k|^2 / 8), no step hand-set."""
    if prior not in ("tv", "l2"):
        raise ValueError(f"unknown prior {prior!r} for the deconvolution; known: tv, l2")
    dtype = frames.dtype
    shape = frames.shape[1:]
    inside_m = inside_mask(shape, inside, dtype)
    data_gram = gram(otf).astype(dtype)
    rho_v = jnp.asarray(1.0, dtype)
    rho_d = jnp.asarray(float(jnp.max(data_gram)) / 8.0, dtype)
    denominator = jnp.maximum(
        rho_v * data_gram + rho_d * gradient_symbol(shape, dtype), jnp.finfo(dtype).tiny
    )
    if x0 is None:
        x0 = tikhonov(frames, otf, jnp.asarray(1e-2, dtype))
    x0 = jnp.asarray(x0, dtype)
    hx = blur(x0, otf)
    g0, g1 = _gradient(x0)
    zeros = jnp.zeros(shape, dtype)
    state = BoundaryState(x0, hx, jnp.zeros_like(hx), g0, g1, zeros, zeros)
    # l2: (weight / 2) ||d||^2 is Tikhonov's weight ||grad x||^2 on the 0.5-scaled data term
    data = (frames * inside_m, inside_m, otf, denominator, jnp.asarray(weight, dtype), rho_v, rho_d)
    final, trace = run_iterations(
        f"admm_{prior}_unknown_boundary",
        _boundary_step(prior),
        x_of,
        state,
        data,
        max_iter=max_iter,
        tol=tol,
        time_budget_s=time_budget_s,
        progress=progress,
        reuse=True,
    )
    trace.step_size = float(rho_d)
    return final.x, trace


def shared_null(
    otf: np.ndarray, lengths, direction_deg: float
) -> tuple[float, tuple[float, float]]:
    """The lowest max_k |H_k| / max_k envelope_k over the frequency grid (DC excluded) and
    where it is. envelope_k = min(1, 1 / (pi L_k |f|)) is what a box's gain decays to anyway,
    so a small ratio means every frame sits in a null there, not merely in its tail."""
    h, w = otf.shape[1:]
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.fftfreq(w)[None, :]
    theta = np.deg2rad(direction_deg)
    along = np.abs(fx * np.cos(theta) - fy * np.sin(theta))
    lengths = np.maximum(np.asarray(lengths, float), 1e-12)[:, None, None]
    envelope = np.minimum(1.0, 1.0 / (np.pi * lengths * np.maximum(along[None], 1e-12)))
    ratio = np.max(np.abs(otf), axis=0) / np.max(envelope, axis=0)
    ratio[0, 0] = np.inf
    i = np.unravel_index(int(np.argmin(ratio)), ratio.shape)
    return float(ratio[i]), (float(fy[i[0], 0]), float(fx[0, i[1]]))
