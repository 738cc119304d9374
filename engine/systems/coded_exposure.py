"""coded_exposure: K coded snapshots of T sub-frames each -> a (K*T, H, W) video.

The published GAP-TV recipe (PnP-SCI): accelerated GAP, 40 iterations, isotropic per-frame TV by
Chambolle with weight 0.3 on a [0, 1] data scale and 5 inner steps.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from api_schemas import JobSpec
from engine.operators import CodedExposure
from engine.solvers import gap_tv
from engine.solvers.driver import ProgressCallback
from engine.systems.common import SystemOutcome, data_scale

TV_WEIGHT = 0.3
TV_INNER_ITERATIONS = 5
GAP_ITERATIONS = 40


def solve(
    spec: JobSpec,
    arrays: dict[str, np.ndarray],
    dtype: np.dtype,
    progress: ProgressCallback | None = None,
) -> SystemOutcome:
    mask = arrays["mask"].astype(dtype)
    meas = arrays["measurements"].astype(dtype)
    if meas.ndim == 2:
        meas = meas[None]
    frames, height, width = mask.shape
    recon = spec.recon

    code_sum = np.sum(mask, axis=0)
    observed = code_sum > 0
    unobserved = int(np.count_nonzero(~observed))
    level = np.where(observed, meas / np.where(observed, code_sum, 1), 0)
    scale, scale_reason = data_scale(recon.data_scale, level, np.broadcast_to(observed, meas.shape))

    weight = TV_WEIGHT if recon.weight is None else recon.weight
    max_iter = recon.max_iter or GAP_ITERATIONS
    op = CodedExposure(jnp.asarray(mask), snapshots=meas.shape[0])
    y = jnp.asarray(meas / np.asarray(scale, dtype))

    x, trace = gap_tv(
        op.mask,
        y,
        weight,
        TV_INNER_ITERATIONS,
        max_iter=max_iter,
        accelerate=True,
        tol=recon.tol,
        time_budget_s=recon.time_budget_s,
        progress=progress,
    )
    y_norm = float(jnp.linalg.norm(y))
    r_norm = float(jnp.linalg.norm(op.forward(x) - y))
    residual = r_norm / y_norm if y_norm > 0 else r_norm

    warnings = []
    if unobserved:
        warnings.append(
            f"{unobserved} of {height * width} pixels are zero in every sub-frame of the mask; "
            "they carry no data and are filled by the prior alone."
        )
    model = {
        "system": "coded_exposure",
        "snapshots": int(meas.shape[0]),
        "frames_per_snapshot": int(frames),
        "frame_shape": [int(height), int(width)],
        "prior": "tv_per_frame",
        "prior_reason": (
            "requested"
            if recon.prior == "tv"
            else "auto: per-frame isotropic TV, the published "
            "GAP-TV prior (the only coded-exposure prior in this version)"
        ),
        "solver": "gap_accelerated",
        "solver_reason": "requested"
        if recon.solver == "gap"
        else "auto: accelerated GAP, the "
        "published GAP-TV solver; the projection is exact because A A^T is diagonal",
        "weight": float(weight),
        "weight_reason": "given by recon.weight"
        if recon.weight is not None
        else (f"published GAP-TV weight {TV_WEIGHT} on the internal [0, 1] scale"),
        "tv_inner_iterations": TV_INNER_ITERATIONS,
        "data_scale": scale,
        "data_scale_reason": scale_reason,
        "unobserved_pixels": unobserved,
    }
    x_out = np.asarray(x) * np.asarray(scale, dtype)
    return SystemOutcome(x=x_out, trace=trace, residual=residual, model=model, warnings=warnings)
