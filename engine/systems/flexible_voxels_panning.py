"""flexible_voxels' panning candidate: the whole scene one image moving at one velocity (a
camera panning over a still scene).

Every pixel samples one sub-interval of its frame, so when the scene is one image x0 moving
at v px a sub-frame, pixel p firing in sub-frame n samples x0 at p - v (n - (N - 1) / 2): the
sampling is P2C2's at spatial factor 1 with the one-hot firing masks
(engine.operators.p2c2.GlobalTranslation), and every measurement of the frame is a sample of
the same x0 instead of a sparse sample of its own sub-frame. With the true velocity, TV-fitted
x0 gained +2.4 to +24 dB over the better single interpretation on the six panning members of
zoo seed 100 at F = 1, where the refined merge gained +0.1 to +5.3.

The velocity is p2c2_translation's search from the flow of the fastest interpretation, its
fits scored on one held-out tenth of the pixels; the merge, its refinement and the candidate
at the velocity found are fitted without another tenth, and the candidate replaces the
refined merge where it predicts that tenth better (p2c2_translation.translation_verdict).
"""

from __future__ import annotations

import time

import jax.numpy as jnp
import numpy as np

from engine.auto.holdout import HeldOut
from engine.operators.flexible_voxels import FlexibleVoxelSampling
from engine.operators.p2c2 import GlobalTranslation
from engine.solvers.driver import Trace
from engine.systems import p2c2_translation as translation

FLOW_ALPHA = 0.2  # the flow's smoothness on the [0, 1] scale: p2c2's, not fitted here
# A velocity that moves the image less than this over the capture's sub-intervals is a still
# scene, which the merge reads exactly at r = 1, where the hold-out overstates its error (it
# scores the interpolation of a pixel that the output keeps): on zoo seed 100 a still shapes
# member's search ended at 0.05 px, predicted the held-out pixels better (z -1.6) and lost
# 15 dB. Every still member of zoo seeds 100, 11, 23, 31-33 and 40-42 (54) ended at 0 to
# 0.9 px of travel, the slow (0.4 px a sub-frame) pans of seeds 100, 11, 23, 40-42, 5 and 7 at
# 3.75 to 7.5: between them, 2. Every capture is searched: a gate on the share of pixels
# the merge read at r = 1 (0.95: stills read 0.99 or more) kept zoo seed 11's slow noisy pan
# (0.98) from the search, -0.91 dB, +4.47 searched
MIN_TRAVEL_PX = 2.0
# FISTA iterations of each search fit and of the verdict's: every sample pixel sees one
# sub-frame of one image (P2C2's sampling at factor 1), so the fit settles far sooner than
# P2C2's at factor 2 (whose pans lost 1.5-8 dB of their verdicts at 50): 50 instead of 150
# gave every member of zoo seed 100 the same gain to 0.01 dB but one (+11.72 -> +12.03)
SEARCH_ITERATIONS = 50
# The candidate must predict the verdict's held-out pixels better by this many standard errors
# of the paired difference: a crossing object of zoo seed 11 read as a pan predicted them
# better at z -0.69 and lost 2.4 dB; the panning members of zoo seeds 100, 11 and the
# translate-only sample of seed 5 that gained were at z -1.5 or lower but one (-0.06, +0.3 dB)
MARGIN_SE = 1.0
# unless the velocity found and the fastest interpretation's flow (the search's first guess,
# from no fit) agree to AGREE_PX a sub-frame: then no margin. A pan of zoo seed 100 found
# within 0.01 px of its flow kept the merge at z -0.91 (+0.13 dB; as a pan +15.7); the
# crossing objects of zoo seeds 100, 11, 23, 31 and 40-44 ended 0.28-2.2 px off their flow
# but one (0.03, z +3.1), the pans 0.01-0.72. Checked on seeds 41-44 (72 members): two pans
# at z -0.05 and -0.87 within 0.01 / 0.08 px, +5.17 / +3.17 -> +6.62 / +13.74 dB, no other
# member changed
AGREE_PX = 0.1


PENALTY_NAMES = {"tv": "TV", "smooth": "quadratic-smoothness"}


def panning_operator(op: FlexibleVoxelSampling, velocity, keep=None) -> GlobalTranslation:
    """One image moving at `velocity` through this firing order; `keep` (F, H, W; None: all)
    says which measurements it fits."""
    return GlobalTranslation(
        op.selector,
        jnp.ones(op.out_shape, op.dtype) if keep is None else keep,
        velocity,
        snapshots=op.frames,
        factor=1,
        pad=translation.canvas_pad(op.frames * op.k),
    )


def candidate(
    op: FlexibleVoxelSampling,
    y: jnp.ndarray,
    split: HeldOut,
    fastest: np.ndarray,
    total: Trace,
) -> dict:
    """The panning candidate on this hold-out split (y on the [0, 1] scale; fastest: the
    fastest interpretation, whose flow is the search's first guess): its velocity, TV weight
    and prediction of every measurement, and what the report says of it. The merge's flow
    reads a pan at 0 to 1/10 of its speed on half of the panning members of the zoo samples;
    the fastest interpretation's, within 0.4 px on all but two of 22."""
    guess = translation.flow_velocity(jnp.asarray(fastest, y.dtype), FLOW_ALPHA)
    pan = translation.searched_candidate(
        lambda v, keep: panning_operator(op, v, keep),
        y,
        split.held,
        np.ones(y.shape, bool),
        float(jnp.mean(y)),
        guess,
        total,
        SEARCH_ITERATIONS,
    )
    velocity = np.asarray(pan["velocity_px"])
    return {**pan, "travel_px": float(np.hypot(*velocity)) * (op.frames * op.k - 1)}


def verdict_margin(pan: dict) -> tuple[float, str]:
    """The margin, in standard errors, the verdict asks of this candidate, and why."""
    gap = float(np.hypot(*np.subtract(pan["velocity_px"], pan["flow_guess_px"])))
    if gap <= AGREE_PX:
        return 0.0, (
            f"no margin: the velocity found is within {gap:.2f} px a sub-frame of the fastest "
            f"interpretation's flow (up to {AGREE_PX:g} asks none)"
        )
    return MARGIN_SE, (
        f"{MARGIN_SE:g} standard errors: the velocity found is {gap:.2f} px a sub-frame off the "
        f"fastest interpretation's flow (over {AGREE_PX:g})"
    )


def hardly_moves(pan: dict) -> bool:
    """Whether the panning image found travels under MIN_TRAVEL_PX over the capture."""
    return pan["travel_px"] < MIN_TRAVEL_PX


def still_refusal(pan: dict) -> dict:
    """The candidate refused where its image hardly moves (a verdict, or the candidate before
    one: then the verdict, and the refinement it needs, are not run)."""
    if pan.get("used", True) and hardly_moves(pan):
        said = pan.get("reason") or f"the search ended at {pan['velocity_px']} px a sub-frame"
        reason = (
            f"{said}, but it travels {pan['travel_px']:.2f} px over the capture, "
            f"under {MIN_TRAVEL_PX:g}: a still scene, which the merge reads exactly"
        )
        refused = {key: value for key, value in pan.items() if key != "prediction"}
        return {**refused, "used": False, "reason": reason}
    return pan


def reconstruct(op: FlexibleVoxelSampling, y: jnp.ndarray, pan: dict) -> tuple[np.ndarray, Trace]:
    """The panning image at the velocity and weight chosen, fitted to every measurement (y on
    the [0, 1] scale): its video (F*K, H, W) on that scale, and the fit's trace."""
    t0 = time.perf_counter()
    panning = panning_operator(op, np.asarray(pan["velocity_px"]))
    x0, trace = translation.fit(
        panning,
        y,
        pan["final_weight"],
        float(jnp.mean(y)),
        translation.FISTA_ITERATIONS,
        pan["final_penalty"],
    )
    trace.stop_reason = (
        f"one image panning at {pan['velocity_px']} px a sub-frame (chosen by hold-out), "
        f"{PENALTY_NAMES[pan['final_penalty']]}-regularised FISTA (the penalty by hold-out), "
        f"{trace.iterations} iterations"
    )
    trace.notes["panning_fit_s"] = time.perf_counter() - t0
    return np.asarray(panning.video(x0)).reshape(op.in_shape), trace
