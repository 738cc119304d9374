"""Generalized alternating projection (GAP) with a plug-in denoiser, plain or accelerated.

For an operator whose A A^T is diagonal (coded exposure, P2C2, any other such operator that is
a pytree), the projection onto {x : A x = y} is exact: x + A^T ((y - A x) / diag(A A^T)). The
solvers take the operator itself, as data: they build none by name. The accelerated form (Liu
et al., PnP-SCI) adds the running sum of residuals back, y1 += y - A x, and projects onto y1
instead.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from engine.colour import tv_colour_3d
from engine.flow import warp
from engine.operators.p2c2 import BrightnessConstancy
from engine.operators.transforms import DCT, Wavelet
from engine.priors.base import L1
from engine.priors.chambolle_tv import tv_denoise_per_frame
from engine.priors.total_variation import TotalVariation
from engine.solvers.common import cg_fixed, reference_norm, x_of
from engine.solvers.driver import ProgressCallback, Trace, run_iterations, stable_kernel


class GapState(NamedTuple):
    x: jax.Array
    y1: jax.Array  # accelerated GAP's running sum of residuals (unused by plain GAP)


# tv_3d_time: a change in time costs this many times a change in space (3 and 10 gave starts
# within 0.4 dB of each other on every member of zoo seed 100; 4 between them, not tuned)
TIME_RATIO = 4.0
DENOISERS = (
    "tv_per_frame",
    "tv_colour_3d",
    "tv_per_frame_static",
    "tv_per_frame_motion",
    "tv_per_frame_constancy",
    "tv_3d",
    "tv_3d_static",
    "tv_3d_time",
    "tv_3d_time_static",
    "dct_3d",
    "wavelet_3d",
)


def motion_average(frames: jax.Array, motion) -> jax.Array:
    """Average each frame with its neighbours carried along the flow where the flow is trusted:
    a brightness-constancy step. motion = (u, v, ok_fw, ub, vb, ok_bw) for the N - 1 pairs."""
    u, v, ok_fw, ub, vb, ok_bw = motion
    nxt = jax.vmap(warp)(frames[1:], u, v) * ok_fw  # frame n+1 seen from frame n
    prv = jax.vmap(warp)(frames[:-1], ub, vb) * ok_bw  # frame n-1 seen from frame n
    total = frames.at[:-1].add(nxt).at[1:].add(prv)
    count = jnp.ones_like(frames).at[:-1].add(ok_fw).at[1:].add(ok_bw)
    return total / count


CONSTANCY_CG_STEPS = 8


def brightness_constancy_prox(x: jax.Array, u, v, ok, strength) -> jax.Array:
    """argmin_z ||z - x||^2 + strength ||B z||^2, B the brightness-constancy residual along
    the trusted forward flow (u, v, ok) between consecutive frames, by warm-started CG.

    Unlike averaging with the neighbours once, this couples the whole sequence: a pixel's
    value is carried along the flow through every frame in which it stays trusted."""
    shape = x.shape  # (K, T, H, W) or (N, H, W): one sequence of frames either way
    op = BrightnessConstancy(shape if x.ndim == 4 else (1, *shape), u, v, ok)

    def apply(z):
        return z + strength * op.adjoint(op.forward(z))

    z = x.reshape(op.in_shape)
    return cg_fixed(apply, z, z, CONSTANCY_CG_STEPS).reshape(shape)


def _denoise(
    name: str, inner: int, x: jax.Array, weight: jax.Array, frames: int, extra
) -> jax.Array:
    """The plug-in denoiser; 3-D priors act on each snapshot's (T, H, W) block."""
    if name == "tv_per_frame":
        return tv_denoise_per_frame(x, weight, inner, early_stop=False)
    if name == "tv_colour_3d":  # (sub-frame, colour) stacks of a Bayer capture: engine.colour
        return tv_colour_3d(x, weight, inner, frames // 3)
    if name in ("tv_per_frame_static", "tv_3d_static", "tv_3d_time_static"):
        # static pixels (extra = (static (H, W) bool, value (H, W))) are modelled once: pinned
        # Pinned before the TV too: GAP's projection moves them off their value (their residual
        # is always zero, so the accelerated y1 stops tracking y there), and TV must not see that.
        static, value = extra
        x = jnp.where(static, value, x)
        return jnp.where(
            static, value, _denoise(name[: -len("_static")], inner, x, weight, frames, ())
        )
    if name == "tv_per_frame_motion":
        flat = tv_denoise_per_frame(x, weight, inner, early_stop=False)
        flat = flat.reshape(-1, *x.shape[-2:])
        return motion_average(flat, extra).reshape(x.shape)
    if name == "tv_per_frame_constancy":
        denoised = tv_denoise_per_frame(x, weight, inner, early_stop=False)
        return brightness_constancy_prox(denoised, *extra)
    block = x.reshape(-1, frames, *x.shape[-2:])
    if name == "tv_3d":
        out = TotalVariation(weight, ndim=3, iterations=inner).prox(block, 1.0)
    elif name == "tv_3d_time":
        prior = TotalVariation(weight, ndim=3, iterations=inner, time_ratio=TIME_RATIO)
        out = prior.prox(block, 1.0)
    elif name == "dct_3d":
        out = L1(weight, DCT(block.shape, 3, block.dtype)).prox(block, 1.0)
    elif name == "wavelet_3d":
        levels = min(2, int(np.log2(frames & -frames)))
        out = L1(weight, Wavelet(block.shape, 3, "db2", levels=levels, dtype=block.dtype)).prox(
            block, 1.0
        )
    else:
        raise ValueError(f"unknown GAP denoiser {name!r}; known: {', '.join(DENOISERS)}")
    return out.reshape(x.shape)


def block_frames(op) -> int:
    """How many frames a 3-D prior smooths together: one snapshot's sub-frames where the
    operator says it has snapshots (`frames_per_snapshot`), else its whole leading axis."""
    return int(getattr(op, "frames_per_snapshot", op.in_shape[0]))


def data_terms(terms, y: jax.Array) -> jax.Array:
    """Each measurement's data term, y's shape and dtype: 1 linear (A x = y), -1 clipped (only
    A x >= y: the sensor saturated at y), 0 left out (a bad pixel). None: all linear."""
    if terms is None:
        return jnp.ones_like(y)
    return jnp.broadcast_to(jnp.asarray(terms, y.dtype), y.shape)


def warm_accumulator(op, x0: jax.Array, terms: jax.Array) -> jax.Array:
    """Accelerated GAP's running sum for a start x0 that is not A^T y: A x0 (on the linear
    measurements), so that the first step is the plain projection y - A x0. The published
    zeros, paired with a warm start, make the first step y - 2 A x0: a kick of about -y that
    throws the start away (a p2c2 start at the upsampled level fell 10-30 dB in one step)."""
    return jnp.where(terms > 0, op.forward(x0), 0.0)


def gap_push(y, yb, y1, terms, accelerate: bool):
    """GAP's step in measurement space under the data terms: the residual (for the report),
    the accelerated accumulator, and what A^T (. / A A^T) moves x by. A clipped measurement
    pushes only up. Accelerated, its accumulator is the level plus a dual that grows while A x
    sits below it and shrinks, never below zero, while A x is above: the bound then holds at
    convergence as the equations do (unaccumulated, the denoiser's pull left a photograph's
    bright fit at 0.88 of the level, 0.46 dB lost)."""
    r = y - yb
    linear = terms > 0
    clipped = terms < 0
    one_sided = jnp.where(clipped, jnp.maximum(r, 0.0), 0.0)
    residual = jnp.where(linear, r, one_sided)
    if accelerate:
        bound = jnp.maximum(y1 + r, y)
        y1 = jnp.where(linear, y1 + r, jnp.where(clipped, bound, 0.0))
        push = jnp.where(linear, y1 - yb, jnp.where(clipped, jnp.maximum(y1 - yb, 0.0), 0.0))
        return residual, y1, push
    return residual, y1, residual


GRAM_PROBE_TOLERANCE = 1e-3  # float32 round-off of A A^T r against diag * r is ~1e-7


@jax.jit
def _gram_and_probe(op, probe: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """A A^T 1, ||A A^T probe - (A A^T 1) probe|| and ||(A A^T 1) probe||, in one compiled
    call (eagerly, a coded operator's per-frame slices cost more than GAP's iterations)."""
    gram = op.forward(op.adjoint(jnp.ones(op.out_shape, op.dtype)))
    expected = gram * probe
    off = jnp.linalg.norm(op.forward(op.adjoint(probe)) - expected)
    return gram, off, jnp.linalg.norm(expected)


def gram_diagonal(op) -> jax.Array:
    """diag(A A^T), after checking on a random probe that A A^T is diagonal: GAP's exact
    projection divides by it, so any other operator is refused, not solved wrongly."""
    probe = jnp.asarray(np.random.default_rng(0).standard_normal(op.out_shape), op.dtype)
    gram, off, scale = _gram_and_probe(op, probe)
    if float(off) > GRAM_PROBE_TOLERANCE * float(scale):
        raise ValueError(
            f"GAP needs an operator whose A A^T is diagonal; {type(op).__name__}'s is not "
            "(use a proximal-gradient or ADMM solver for it)"
        )
    return gram


# A pixel that (nearly) no sub-frame sees: a calibrated mask's leak or a sub-pixel shifted
# code can leave sum_t mask_t^2 a thousandth of the usual, and dividing by it multiplies the
# noise a thousandfold (a 0.001 px shift of a 0/1 mask lost 12 dB on a noisy zoo scene).
# Below this fraction of the mean it is floored: the projection is then damped there, not
# exact, and the prior carries the pixel (a 0/1 mask's least-seen pixel is 1/4 of the mean).
GRAM_FLOOR = 0.01


def projection_gram(op) -> jax.Array:
    """diag(A A^T), floored at GRAM_FLOOR of its mean (pixels never seen: 1, the prior's)."""
    gram = gram_diagonal(op)
    floor = GRAM_FLOOR * jnp.mean(gram)
    return jnp.where(gram > 0, jnp.maximum(gram, floor), jnp.ones_like(gram))


@functools.cache
def _gap_step(accelerate: bool, denoiser: str | None, inner: int):
    """One GAP iteration then the denoiser (None: no denoiser, weight 0).

    It reports the relative residual ||y - A x|| / ||y|| of the iterate it starts from.
    """

    @stable_kernel
    def step(state: GapState, data):
        op, y, gram, weight, y_norm, extra, terms = data
        yb = op.forward(state.x)
        residual, y1, push = gap_push(y, yb, state.y1, terms, accelerate)
        x = state.x + op.adjoint(push / gram)
        if denoiser is not None:
            x = _denoise(denoiser, inner, x, weight, block_frames(op), extra)
        return GapState(x, y1), jnp.linalg.norm(residual) / y_norm, jnp.nan

    return step


def gap_denoise(
    op,
    y: jax.Array,
    denoiser: str,
    weight: float,
    inner: int,
    max_iter: int,
    accelerate: bool = True,
    tol: float | None = None,
    time_budget_s: float | None = None,
    progress: ProgressCallback | None = None,
    extra=(),
    x0=None,
    terms=None,
) -> tuple[jax.Array, Trace]:
    """GAP with a plug-in denoiser from DENOISERS (`inner`: its inner iterations), for an
    operator `op` (a pytree) whose A A^T is diagonal, checked (gram_diagonal). `extra` is
    data the denoiser needs (the flow for tv_per_frame_motion). `terms` (see
    data_terms): which measurements are linear, clipped or left out; GAP projects onto what
    they say and the prior fills the rest."""
    if denoiser not in DENOISERS:
        raise ValueError(f"unknown GAP denoiser {denoiser!r}; known: {', '.join(DENOISERS)}")
    gram = projection_gram(op)
    step = _gap_step(accelerate, denoiser if weight > 0 else None, inner)
    terms = data_terms(terms, y)
    y_norm = reference_norm(y * (terms != 0))
    weight = jnp.asarray(weight if weight > 0 else 1.0, y.dtype)
    data = (op, y, gram, weight, y_norm, extra, terms)
    if x0 is None:  # the published start: A^T y with a zero running sum (y left out: 0)
        start = GapState(op.adjoint(jnp.where(terms != 0, y, 0.0)), jnp.zeros_like(y))
    else:
        x0 = jnp.asarray(x0, y.dtype)
        start = GapState(x0, warm_accumulator(op, x0, terms))
    final, trace = run_iterations(
        "gap_accelerated" if accelerate else "gap",
        step,
        x_of,
        start,
        data,
        max_iter=max_iter,
        tol=tol,
        time_budget_s=time_budget_s,
        progress=progress,
        reuse=True,
    )
    trace.step_size = 1.0  # exact projection: (A A^T)^{-1} is applied, no step to choose
    trace.notes["denoiser"] = denoiser
    return final.x, trace


def gap_tv(
    op,
    y: jax.Array,
    weight: float,
    tv_iterations: int,
    max_iter: int,
    accelerate: bool = True,
    tol: float | None = None,
    time_budget_s: float | None = None,
    progress: ProgressCallback | None = None,
) -> tuple[jax.Array, Trace]:
    """The published GAP-TV: per-frame Chambolle TV (scikit-image's capped iteration)."""
    return gap_denoise(
        op,
        y,
        "tv_per_frame",
        weight,
        tv_iterations,
        max_iter,
        accelerate,
        tol,
        time_budget_s,
        progress,
    )
