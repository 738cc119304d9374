"""p2c2 with `model.bayer`: a coarse colour sensor's raw mosaic -> (K*T, H, W, 3) linear RGB.

Each coarse pixel's filter colours the s x s block it sums, so the capture is a p2c2 of 3T
sub-frames whose mask for colour c is mask_t * [colour of the block == c] (engine.colour): A A^T
stays diagonal and GAP applies at full resolution. At s = 2 a coarse pixel sees 96 unknowns
(4 pixels x 8 sub-frames x 3 colours), and GAP with colour TV alone, from the naive reading,
fell below the published-style pipeline on four of six held-out colour scenes. So:
1. each of the four Bayer planes of the sensor is its own mono p2c2 (the patches it sees,
   reconstructed by reconstruct_mono, flow rounds included);
2. the planes are put back per sub-frame and each colour's missing patches filled
   (engine.colour.block_demosaic): the published pipeline, extended to blocks;
3. from there, GAP at full resolution over all three colours with colour-coupled 3-D TV
   (luminance / chroma, the chroma weighted more), which uses what one colour's edges say
   of the others.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from api_schemas import JobSpec
from engine.colour import CHROMA_WEIGHT_FACTOR, block_demosaic, colour_mask
from engine.measurement_validity import excluded_warnings
from engine.operators.p2c2 import P2C2
from engine.solvers.driver import ProgressCallback, Trace
from engine.solvers.gap import gap_denoise
from engine.systems.common import SystemOutcome
from engine.systems.p2c2 import TV_INNER, Capture, linear_residual, reconstruct_mono

# p2c2's choice on the first plane, the panning candidate's verdict and velocity included
ITERATION_REPORT = ("iterations", "iterations_scores", "iterations_reason", "global_translation")

# Fitted on colour scenes seeds 0, 2, 3 (scenes.colour, 48 x 48, T = 8, s = 2) from
# {0.01, 0.03, 0.1} and {20, 40, 80} iterations (20 as good as 80); checked on seeds 10-15.
REFINE_WEIGHT = 0.01
REFINE_ITERATIONS = 20


def solve_colour(
    spec: JobSpec, capture: Capture, progress: ProgressCallback | None
) -> SystemOutcome:
    model_spec, recon = spec.model, spec.recon
    s, pattern = model_spec.spatial_factor, model_spec.bayer
    k = capture.y.shape[0]
    t, h, w = capture.mask.shape
    dtype = capture.mask.dtype

    total = Trace(solver="p2c2_colour_planes_then_gap_colour_tv")
    mosaic = np.zeros((k * t, h, w), dtype)
    planes, chosen = [], None
    for index, (dy, dx) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
        if progress is not None:
            progress(index / 5)
        plane = capture.plane(dy, dx, s)
        # the GAP run length, and whether the scene pans and how fast, are chosen on the first
        # plane and kept for the other three: they see the same scene, motion and noise, and
        # the hold-out costs three times the plane's solve
        outcome = reconstruct_mono(spec, plane, None, chosen)
        if chosen is None:
            chosen = {
                **{key: outcome.model[key] for key in ITERATION_REPORT if key in outcome.model},
                "iterations_plane": [dy, dx],
            }
        total.absorb(outcome.trace)
        rows, cols = capture.plane_pixels(dy, dx, s)
        mosaic[np.ix_(range(k * t), rows, cols)] = outcome.x
        planes.append({"plane": [dy, dx], "flow_rounds": outcome.model["flow_rounds"]})
    rgb = block_demosaic(mosaic, pattern, s)  # (K*T, H, W, 3), input units
    start = rgb.reshape(k, t, h, w, 3).transpose(0, 1, 4, 2, 3).reshape(k, 3 * t, h, w)
    start = jnp.asarray(start / np.asarray(capture.scale, dtype), dtype)

    op = P2C2(jnp.asarray(colour_mask(capture.mask, pattern, s)), snapshots=k, factor=s)
    weight = REFINE_WEIGHT if recon.weight is None else recon.weight
    iterations = recon.max_iter or REFINE_ITERATIONS
    if progress is not None:
        progress(4 / 5)
    x, trace = gap_denoise(
        op,
        capture.y,
        "tv_colour_3d",
        weight,
        TV_INNER,
        iterations,
        x0=start,
        terms=capture.data_terms,
    )
    total.absorb(trace)
    total.stop_reason = (
        "each Bayer plane a mono p2c2 (GAP-TV 3-D, then brightness-constancy rounds), block "
        f"demosaicking, then {iterations} GAP iterations with colour 3-D TV at full resolution"
    )
    if progress is not None:
        progress(1.0)
    video = np.asarray(x).reshape(k * t, 3, h, w).transpose(0, 2, 3, 1)
    model = {
        "system": "p2c2",
        "bayer": pattern,
        "spatial_factor": s,
        "snapshots": k,
        "frames_per_snapshot": t,
        "prior": "per Bayer plane: the mono p2c2 pipeline; then tv_colour_3d at full resolution",
        "prior_reason": (
            "a Bayer sensor: each coarse pixel measures one colour of its block, so the other "
            "two come from the prior. The four planes reconstructed alone and demosaicked start "
            "a full-resolution GAP whose 3-D TV on a luminance / chroma basis (chroma "
            f"{CHROMA_WEIGHT_FACTOR:g}x the weight) couples the colours"
        ),
        "solver": "gap_accelerated",
        "solver_reason": "GAP: A A^T stays diagonal with one colour per coarse pixel",
        "weight": float(weight),
        "weight_reason": "given by recon.weight"
        if recon.weight is not None
        else f"{REFINE_WEIGHT:g} on the internal [0, 1] scale, fitted on colour zoo scenes",
        "planes": planes,
        "plane_iterations": chosen,
        **capture.fields,
    }
    return SystemOutcome(
        x=video * np.asarray(capture.scale, video.dtype),
        trace=total,
        residual=linear_residual(op, x, capture.y, capture.terms == 1),
        model=model,
        warnings=excluded_warnings(capture.fields),
    )
