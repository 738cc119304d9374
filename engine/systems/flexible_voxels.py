"""flexible_voxels (Gupta et al.): one capture, every space-time trade-off.

Each b x b block fires its K = b*b pixels in K sub-intervals of the frame. For every temporal
factor r dividing K the capture is rebinned into r frames per frame, each from the K/r pixels
per block that fired in that bin, filled in by normalised convolution (and keeping each
measured pixel exactly). Then the motion-aware merge: optical flow on the fastest
interpretation (r = K) gives each pixel's speed, and each pixel takes the finest spatial
resolution (smallest r) whose motion over one bin stays under about one pixel, scaled by that
interpretation's sample spacing sqrt(r) (its interpolation already blurs that much; with the
bare one-pixel rule the merge lost to the r = 4 interpretation on the simulated scene).
"""

from __future__ import annotations

import math
import time

import jax
import jax.numpy as jnp
import numpy as np
from jax.scipy.signal import convolve2d

from api_schemas import JobSpec
from engine.flow import flow
from engine.operators.flexible_voxels import FlexibleVoxelSampling, multiresolution_order
from engine.solvers.driver import ProgressCallback, Trace
from engine.systems.common import SystemOutcome

MAX_MOTION_PER_BIN_PX = 1.0  # at full resolution; an interpretation's sample spacing scales it
CHANGE_THRESHOLD = 0.02  # of the capture's range: a same-pixel change below this is no motion


def _divisors(k: int) -> list[int]:
    return [r for r in range(1, k + 1) if k % r == 0]


def _tent(radius: int, dtype) -> jnp.ndarray:
    t = 1.0 - np.abs(np.arange(-radius, radius + 1)) / (radius + 1)
    return jnp.asarray(np.outer(t, t), dtype)


def interpretation(op: FlexibleVoxelSampling, y: jnp.ndarray, r: int) -> jnp.ndarray:
    """The capture read as r frames per frame, expanded back to K sub-frames: (F*K, H, W)."""
    k = op.k
    length = k // r
    bins = op.subinterval // length  # (H, W): the bin each pixel fired in
    kernel = _tent(max(1, math.ceil(math.sqrt(r))), y.dtype)
    frames = []
    for q in range(r):
        fired = (bins == q).astype(y.dtype)

        def fill(frame, fired=fired):
            num = convolve2d(frame * fired, kernel, mode="same")
            den = convolve2d(fired, kernel, mode="same")
            filled = num / jnp.maximum(den, jnp.finfo(y.dtype).tiny)
            return jnp.where(fired > 0, frame, filled)  # measured pixels stay exact

        frames.append(jax.vmap(fill)(y))  # (F, H, W) for bin q
    stacked = jnp.stack(frames, axis=1)  # (F, r, H, W)
    return jnp.repeat(stacked, length, axis=1).reshape(op.in_shape)


def _speed(fastest: jnp.ndarray, k: int) -> np.ndarray:
    """Per frame and pixel, the fastest motion in px per sub-interval (F, H, W).

    Flow is taken between the same bin of consecutive frames of the r = K interpretation: those
    two sub-frames come from the same pixels, so a static scene shows no motion at all, where
    neighbouring bins (different pixels, interpolated differently) would show false motion.
    A single frame has no motion estimate and is taken as static."""
    frames, _, height, width = fastest.shape
    if frames < 2:
        return np.zeros((frames, height, width), np.float32)
    first = fastest[:-1].reshape(-1, height, width)
    second = fastest[1:].reshape(-1, height, width)
    u, v = jax.vmap(flow)(first, second)
    # Horn-Schunck's smoothness spreads motion into the static surround; where the same pixels
    # did not change between the two frames, nothing moved there, whatever the flow says.
    span = jnp.maximum(jnp.max(fastest) - jnp.min(fastest), jnp.finfo(fastest.dtype).tiny)
    changed = jnp.abs(second - first) > CHANGE_THRESHOLD * span
    magnitude = jnp.where(changed, jnp.sqrt(u * u + v * v), 0.0)
    per_pair = np.asarray(magnitude).reshape(frames - 1, k, height, width) / k
    per_pair = per_pair.max(axis=1)  # over the bins of the frame pair
    return np.concatenate([per_pair, per_pair[-1:]], axis=0)  # last frame: its last pair


def solve(
    spec: JobSpec,
    arrays: dict[str, np.ndarray],
    dtype: np.dtype,
    progress: ProgressCallback | None = None,
) -> SystemOutcome:
    t0 = time.perf_counter()
    model_spec = spec.model
    b = model_spec.block
    order = (
        multiresolution_order(b)
        if model_spec.firing_order is None
        else np.asarray(model_spec.firing_order)
    )
    meas = arrays["measurements"].astype(dtype)
    if meas.ndim == 2:
        meas = meas[None]
    frames, height, width = meas.shape
    op = FlexibleVoxelSampling(order, frames, height, width, dtype)
    k = op.k
    y = jnp.asarray(meas)

    factors = _divisors(k)
    videos = {r: interpretation(op, y, r) for r in factors}
    if progress is not None:
        progress(0.5)

    speed = _speed(videos[k].reshape(frames, k, height, width), k)
    from scipy.ndimage import maximum_filter

    speed = maximum_filter(speed, size=(1, b, b))  # a moving edge moves its neighbourhood too
    # finest resolution whose motion over one bin (K/r sub-intervals) stays under a pixel
    choice = np.full(speed.shape, k, dtype=np.int64)
    for r in reversed(factors):
        # motion blur below the interpretation's own sample spacing (sqrt(r) px) costs nothing
        allowed = MAX_MOTION_PER_BIN_PX * math.sqrt(r)
        choice = np.where(speed * (k / r) <= allowed, r, choice)
    stack = np.stack([np.asarray(videos[r]).reshape(frames, k, height, width) for r in factors])
    index = np.searchsorted(factors, choice)  # (F, H, W) into factors
    merged = np.take_along_axis(stack, index[None, :, None], axis=0)[0].reshape(op.in_shape)
    if progress is not None:
        progress(1.0)

    residual_norm = float(jnp.linalg.norm(op.forward(jnp.asarray(merged)) - y))
    y_norm = float(jnp.linalg.norm(y))
    trace = Trace(
        solver="rebin_and_motion_aware_merge",
        iterations=0,
        stop_reason="direct: rebinning and a per-pixel choice, no iterations",
        solve_s=time.perf_counter() - t0,
    )
    shares = {str(r): float(np.mean(choice == r)) for r in factors}
    model = {
        "system": "flexible_voxels",
        "block": b,
        "subintervals_per_frame": k,
        "firing_order": order.tolist(),
        "firing_order_reason": "given"
        if model_spec.firing_order is not None
        else "default multi-resolution (ordered-dither) order",
        "interpretations": factors,
        "max_motion_per_bin_px": MAX_MOTION_PER_BIN_PX,
        "share_of_pixels_per_interpretation": shares,
        "merge_reason": "per pixel, the smallest temporal factor r whose motion over one bin "
        "(flow between the same bin of consecutive frames of the r = K interpretation, max "
        f"over the bins, kept only where those pixels changed by over {CHANGE_THRESHOLD:g} of "
        f"the range, dilated by one block) is at most {MAX_MOTION_PER_BIN_PX:g} px times its "
        "sample spacing sqrt(r)",
    }
    extras = {"interpretation_map": choice.astype(np.int32)}
    for r in factors:
        extras[f"interpretation_r{r}"] = np.asarray(videos[r])
    return SystemOutcome(
        x=merged,
        trace=trace,
        residual=residual_norm / y_norm if y_norm > 0 else residual_norm,
        model=model,
        extras=extras,
    )
