"""p2c2 (Reddy et al.): coded exposure seen by a sensor s times coarser.

A A^T is diagonal here too (each low-resolution pixel sums its own s x s block), so GAP's exact
projection applies. Recovery:
1. GAP with per-frame TV. The seed starts from wavelet/DCT sparsity; measured on the simulated
   scene, L1 in a 3-D DCT or Haar basis (FISTA, continuation) gave 20.0 dB, no better than
   upsampling the coarse frames (20.1), while GAP-TV gives 22.3, so TV starts the loop.
2. Optical flow on that video, forward and backward, keeping only pixels where the two cancel
   (occlusions fail the check).
3. GAP again from there, its denoiser now TV followed by a brightness-constancy re-solve:
   argmin_z ||z - x||^2 + CONSTANCY_STRENGTH ||B z||^2 by CG, B the residual of each frame
   against the next one carried back along the trusted flow. Steps 2-3 repeat
   `flow_iterations` times.
Measured at T = 8, s = 2 on 64x64 scenes: a textured disc over a textured background gains
+1.5 to +1.9 dB after 2 rounds (3 seeds), +1.7 to +2.3 after 3; the flat disc over a smooth
background only +0.4 to +0.6, since flow finds little to lock onto there (0.9 px mean error on
GAP-TV's frames against 0.2 px on the true ones; with the true flow the same re-solve gains
+3.3 dB).
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from api_schemas import JobSpec
from engine.flow import CONSISTENCY_PX, consistent_flow
from engine.operators.p2c2 import P2C2
from engine.solvers.driver import ProgressCallback, Trace
from engine.solvers.gap import gap_denoise
from engine.systems.common import SystemOutcome, data_scale

TV_WEIGHT, TV_INNER, GAP_ITERATIONS = 0.3, 5, 40
# Flow smoothness 0.2 (not flow's 0.05: coded artefacts otherwise read as motion; mean flow
# error 0.94 against 1.46 px) and constancy strength 4 (16 gained nothing more): both from
# the simulated scene.
FLOW_ALPHA, CONSTANCY_STRENGTH = 0.2, 4.0


def solve(
    spec: JobSpec,
    arrays: dict[str, np.ndarray],
    dtype: np.dtype,
    progress: ProgressCallback | None = None,
) -> SystemOutcome:
    model_spec, recon = spec.model, spec.recon
    s = model_spec.spatial_factor
    mask = arrays["mask"].astype(dtype)
    meas = arrays["measurements"].astype(dtype)
    if meas.ndim == 2:
        meas = meas[None]
    k = meas.shape[0]
    t, h, w = mask.shape
    op = P2C2(jnp.asarray(mask), snapshots=k, factor=s)

    code_sum = np.asarray(op.forward(jnp.ones(op.in_shape, dtype)))  # per low-res pixel
    observed = code_sum > 0
    level = np.where(observed, meas / np.where(observed, code_sum, 1), 0)
    scale, scale_reason = data_scale(recon.data_scale, level, observed)
    y = jnp.asarray(meas / np.asarray(scale, dtype))
    weight = TV_WEIGHT if recon.weight is None else recon.weight
    iterations = recon.max_iter or GAP_ITERATIONS
    kind = ("p2c2", s)

    total = Trace(solver="p2c2_gap_tv_then_flow")
    x, trace = gap_denoise(op.mask, y, "tv_per_frame", weight, TV_INNER, iterations, kind=kind)
    total.absorb(trace)
    rounds = []
    for round_index in range(model_spec.flow_iterations):
        if progress is not None:
            progress((round_index + 1) / (model_spec.flow_iterations + 1))
        t0 = time.perf_counter()
        u, v, ok, *_ = consistent_flow(x.reshape(k * t, h, w), FLOW_ALPHA)
        motion = jax.block_until_ready((u, v, ok, jnp.asarray(CONSTANCY_STRENGTH, y.dtype)))
        total.solve_s += time.perf_counter() - t0  # the flow is part of the solve
        x, trace = gap_denoise(
            op.mask,
            y,
            "tv_per_frame_constancy",
            weight,
            TV_INNER,
            iterations,
            kind=kind,
            extra=motion,
            x0=x,
        )
        total.absorb(trace)
        rounds.append({"trusted_flow_fraction": float(jnp.mean(ok))})
    total.stop_reason = (
        f"GAP-TV, then {model_spec.flow_iterations} brightness-constancy GAP runs "
        f"of {iterations} iterations"
    )
    if progress is not None:
        progress(1.0)
    y_norm = float(jnp.linalg.norm(y))
    r_norm = float(jnp.linalg.norm(op.forward(x) - y))
    model = {
        "system": "p2c2",
        "spatial_factor": s,
        "snapshots": k,
        "frames_per_snapshot": t,
        "prior": "tv_per_frame, then tv_per_frame + brightness constancy along the flow",
        "constancy_strength": CONSTANCY_STRENGTH,
        "flow_alpha": FLOW_ALPHA,
        "prior_reason": "GAP-TV starts the loop: DCT/Haar sparsity measured no better than "
        "upsampling on the simulated scene",
        "weight": float(weight),
        "flow": f"pyramidal Horn-Schunck, forward/backward consistency < {CONSISTENCY_PX} px",
        "flow_rounds": rounds,
        "data_scale": scale,
        "data_scale_reason": scale_reason,
    }
    x_out = np.asarray(x).reshape(k * t, h, w) * np.asarray(scale, dtype)
    return SystemOutcome(
        x=x_out, trace=total, residual=r_norm / y_norm if y_norm else r_norm, model=model
    )
