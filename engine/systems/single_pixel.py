"""single_pixel: one number per micro-mirror pattern -> an image, or F frames.

Hadamard patterns go through the fast Walsh-Hadamard operator (no matrix held); uploaded and
Rademacher patterns are one dense (M, N) int8/float matrix. Recovery: PDHG on
0.5 ||A x - y||^2 + w TV(x) (per frame) or + w ||db2 wavelets of x||_1, x >= 0.
With F > 1 each window is recovered as its own frame (CS-MUVI's flow-coupled video is not
built yet).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from api_schemas import JobSpec
from api_schemas.single_pixel import hadamard_indices, rademacher_patterns
from engine.operators.single_pixel import DensePatterns, HadamardPatterns
from engine.operators.transforms import Wavelet
from engine.solvers import pdhg
from engine.solvers.driver import ProgressCallback
from engine.systems.common import SystemOutcome, data_scale

# On the internal [0, 1] scale with A scaled by 1/sqrt(N); from a sweep on the simulated
# 64x64 scene (scenes.single_pixel) at 10% measurements.
TV_WEIGHT, WAVELET_WEIGHT, ITERATIONS = 8e-3, 8e-3, 1000


def operator_for(model, arrays: dict, m: int, dtype):
    h, w = model.image_shape
    gen = model.patterns_generator
    if gen is None:
        patterns = arrays["patterns"]
        stored = patterns.astype(np.int8) if np.all(np.abs(patterns) <= 1) else patterns
        return DensePatterns(stored, model.frames, dtype), "uploaded, dense"
    if gen.type == "hadamard_scrambled":
        rows, cols = hadamard_indices(gen, m, h * w)
        return HadamardPatterns(rows, cols, model.frames, (h, w), dtype), (
            f"hadamard_scrambled seed {gen.seed}, fast Walsh-Hadamard (no matrix held)"
        )
    patterns = rademacher_patterns(gen, m, (h, w))
    return DensePatterns(patterns, model.frames, dtype), f"rademacher seed {gen.seed}, dense int8"


def solve(
    spec: JobSpec,
    arrays: dict[str, np.ndarray],
    dtype: np.dtype,
    progress: ProgressCallback | None = None,
) -> SystemOutcome:
    model, recon = spec.model, spec.recon
    meas = arrays["measurements"].astype(dtype)
    m = meas.shape[0]
    op, source = operator_for(model, arrays, m, dtype)
    n = op.n
    meas = meas * op.scale  # the raw sums <pattern_m, x>, on the operator's 1/sqrt(N) scale
    # the back-projection keeps about M/N of the image per window: undo that share
    back = np.asarray(op.adjoint(jnp.asarray(meas, dtype)))
    level = np.abs(back) * (n / op.per_window)
    scale, scale_reason = data_scale(recon.data_scale, level, np.ones(level.shape, bool))
    y = jnp.asarray(meas / np.asarray(scale, dtype))

    if model.prior == "tv":
        weight = TV_WEIGHT if recon.weight is None else recon.weight
        kwargs = {"tv_weight": weight, "tv_ndim": 2}
    else:
        weight = WAVELET_WEIGHT if recon.weight is None else recon.weight
        kwargs = {
            "l1_weight": weight,
            "l1_transform": Wavelet(op.in_shape, 2, "db2", levels=3, dtype=dtype),
        }
    x, trace = pdhg(
        op,
        y,
        nonnegative=True,
        max_iter=recon.max_iter or ITERATIONS,
        tol=recon.tol,
        time_budget_s=recon.time_budget_s,
        progress=progress,
        **kwargs,
    )
    residual = float(jnp.linalg.norm(op.forward(x) - y) / max(float(jnp.linalg.norm(y)), 1e-30))
    report_model = {
        "system": "single_pixel",
        "image_shape": list(model.image_shape),
        "frames": model.frames,
        "measurements_per_frame": op.per_window,
        "measurement_ratio": op.per_window / n,
        "patterns": source,
        "prior": model.prior,
        "weight": float(weight),
        "weight_reason": "given by recon.weight"
        if recon.weight is not None
        else "default on the internal [0, 1] scale, from a sweep on a simulated scene",
        "video": "each window recovered on its own" if model.frames > 1 else None,
        "data_scale": scale,
        "data_scale_reason": scale_reason,
    }
    warnings = []
    gen = model.patterns_generator
    if model.frames > 1 and gen is not None and gen.type == "hadamard_scrambled":
        warnings.append(
            "hadamard_scrambled with frames > 1: only the first window holds row 0 (the "
            "all-ones pattern), so the other frames' mean brightness is barely measured."
        )
    return SystemOutcome(
        x=(np.asarray(x) * scale).astype(dtype),
        trace=trace,
        residual=residual,
        model=report_model,
        warnings=warnings,
    )
