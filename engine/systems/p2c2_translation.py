"""p2c2's global-translation candidate: the whole scene moving at one constant velocity (a
camera panning over a still scene, or a still one: velocity zero).

Then every sub-frame is one image x0 shifted by v (n - (N - 1) / 2) px, n the sub-frame's
index over all N = K T of them, and the unknowns are x0 alone (on a canvas padded by the
largest travel) instead of N frames: a capture of h w coarse pixels then determines H W + a
margin unknowns, not N H W. With the true velocity, TV-regularised least squares on x0 gained
+5.4 to +10.9 dB over the upsampled coarse level on the six panning members of zoo seed 100,
where the flow pipeline gained +0.7 to +4.9.

The velocity is searched on the measurements the hold-out keeps: each velocity tried is
fitted to them and scored by how well it predicts the held-out ones. The first pass's flow
(its median over the trusted pixels) gives the direction roughly but a small and varying part
of the speed (the coded first pass is smoother in time than the scene), so zero and speeds
out along that direction are tried (ray_search), then single steps on either axis of 0.5 and
0.25 px while one predicts better (compass_search), then the vertex of a parabola through the
objectives (data misfit plus TV) on each axis, kept if it predicts better. Between far-apart
velocities the objective misleads (a still image always reached a lower one, moving or not);
near the truth it is smooth, where the held-out misses are noisy (their minima up to 0.3 px
off). The prediction of the held-out measurements at the velocity found then competes with
the flow pipeline's in p2c2.choose_iterations.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from engine.auto.holdout import HELD_OUT_FRACTION, HELD_OUT_SEED, held_out_squared, paired_z
from engine.flow import consistent_flow
from engine.operators.p2c2 import GlobalTranslation
from engine.priors.smoothness import gradient_energy, gradient_energy_gradient
from engine.priors.total_variation import TotalVariation
from engine.solvers.common import NORM_SAFETY, reference_norm, x_of
from engine.solvers.driver import Trace, run_iterations, stable_kernel

MAX_SPEED_PX = 3.0  # px per sub-frame the canvas has room for (the zoo pans at up to 2)
# TV weight on the internal scale: from {0.003, 0.01, 0.03} with the true velocity on the six
# panning members of zoo seed 100 (the best per member 0.003 to 0.03; 0.01 within 1.5 dB of
# each member's best)
TRANSLATION_WEIGHT = 0.01
# and at the velocity found the hold-out picks the weight among these multiples of it, or a
# quadratic smoothness penalty (0.5 w ||D x0||^2) at SMOOTH_FACTORS times the operator's
# ||A||^2 (the data term's curvature: flexible_voxels' is about 1.4, p2c2's at factor 2 about
# 80): TV alone left flexible_voxels' smooth pans of zoo seeds 11 and 23 1.6-8 dB below the
# refined merge; with the true velocity the penalty at 0.03-0.1 (||A||^2 ~ 1) fitted them
# 1.5-5 dB better than TV's best weight, a natural pan alike (42.2 against 42.1 dB)
WEIGHT_FACTORS = (0.3, 1.0, 3.0)
SMOOTH_FACTORS = (0.01, 0.03, 0.1, 0.3)
PENALTIES = ("tv", "smooth")
FISTA_ITERATIONS, SEARCH_ITERATIONS, TV_INNER = 150, 150, 10
# Power iterations for each fit's step: a panning operator's top eigenvalues lie close, so the
# default run (to rtol 1e-6, up to 1000) took 0.7-1.2 s a fit, three times the fit; 100 came
# within 0.5 % of 1000's estimate at four velocities (flexible_voxels' 64x64 sampling), well
# inside NORM_SAFETY's 5 %
POWER_ITERATIONS = 100
# The first pass's flow reads the direction of a pan to within 16 degrees, but from 1/2 to
# 1/28 of its speed (pans of translate-only zoo samples 5 and 7 reading 0.1 px or more: it is
# smoother in time than the scene), so the search goes out along that direction at these
# speeds (up to the canvas's MAX_SPEED_PX) and then steps on each axis; the held-out misses
# were lowest in a basin ~0.5 px wide around the truth, hence the steps
RAY_SPEEDS_PX = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0)
REFINE_PX = 0.25
COMPASS_STEPS_PX, COMPASS_MOVES = (0.5, REFINE_PX), 4
# Below this median flow (px a sub-frame) on the first pass the search is not run: still and
# crossing-object members of zoo seed 100 read at most 0.05 px; a noisy slow pan of zoo seed
# 11 read 0.055 and the search, led by the noise, went the wrong way and won the verdict
# (-2.3 dB; translation_verdict now refuses a velocity against the flow), and another
# (1.5 px, 2 % noise, read 0.054) ended 0.5 px off, won the verdict at z -0.4 and lost 8 dB;
# zoo seed 100's slow pan read 0.099 (+0.7 dB skipped, +3.5 dB searched), a colour
# plane panning at 1 px read 0.095. Between them, 0.07; the search is 12-25 fits, most of a
# p2c2 capture's time
MIN_FLOW_PX = 0.07


def canvas_pad(frames: int) -> int:
    """The canvas margin for N sub-frames at up to MAX_SPEED_PX: the largest travel from the
    middle sub-frame, and a pixel for the interpolation."""
    return int(np.ceil(MAX_SPEED_PX * (frames - 1) / 2)) + 1


class FistaState(NamedTuple):
    x: jax.Array
    z: jax.Array  # the extrapolated point
    t: jax.Array


@functools.cache
def _fista_step(inner: int, penalty: str = "tv"):
    @stable_kernel
    def step(state: FistaState, data):
        op, y, step_size, weight, y_norm = data
        miss = op.forward(state.z) - y
        gradient = op.adjoint(miss)
        if penalty == "smooth":
            x = state.z - step_size * (gradient + weight * gradient_energy_gradient(state.z))
        else:
            prior = TotalVariation(weight, ndim=2, iterations=inner)
            x = prior.prox(state.z - step_size * gradient, step_size)
        t = (1.0 + jnp.sqrt(1.0 + 4.0 * state.t * state.t)) / 2.0
        z = x + ((state.t - 1.0) / t) * (x - state.x)
        return FistaState(x, z, t), jnp.linalg.norm(miss) / y_norm, jnp.nan

    return step


def fit(
    op: GlobalTranslation,
    y: jax.Array,
    weight: float,
    start: float,
    iterations: int,
    penalty: str = "tv",
) -> tuple:
    """Least squares on x0 with weight TV(x0) (penalty "tv") or weight gradient_energy(x0)
    ("smooth") by FISTA (step 1/L, L by power iteration, plus 8 weight for the smooth
    penalty's own part), from a flat canvas at `start`: (x0, trace)."""
    if penalty not in PENALTIES:
        raise ValueError(f"unknown penalty {penalty!r}; known: {', '.join(PENALTIES)}")
    x0 = jnp.broadcast_to(jnp.asarray(start, op.dtype), op.in_shape)
    lipschitz = op.norm_squared(POWER_ITERATIONS) * NORM_SAFETY
    if penalty == "smooth":
        lipschitz += 8.0 * weight
    lipschitz = max(lipschitz, float(np.finfo(op.dtype).tiny))
    data = (
        op,
        y * op.keep,
        jnp.asarray(1.0 / lipschitz, op.dtype),
        jnp.asarray(weight, op.dtype),
        reference_norm(y * op.keep),
    )
    state = FistaState(x0, x0, jnp.asarray(1.0, op.dtype))
    final, trace = run_iterations(
        f"fista_{penalty}_global_translation",
        _fista_step(TV_INNER, penalty),
        x_of,
        state,
        data,
        max_iter=iterations,
        reuse=True,
    )
    return final.x, trace


def objective(
    op: GlobalTranslation, x0: jax.Array, y: jax.Array, weight: float, penalty: str = "tv"
) -> float:
    """0.5 ||A x0 - y||^2 + the penalty over the fitted measurements (inf if not finite): what
    the fit minimised. Within a few tenths of a pixel of the true velocity it was lowest at
    the truth on zoo seed 100's panning members (TV)."""
    miss = op.forward(x0) - y * op.keep
    if penalty == "smooth":
        prior = weight * float(gradient_energy(x0))
    else:
        prior = float(TotalVariation(weight, ndim=2).value(x0))
    value = 0.5 * float(jnp.sum(miss * miss)) + prior
    return value if np.isfinite(value) else np.inf


def flow_velocity(video: jax.Array, alpha: float) -> np.ndarray:
    """(vy, vx): the median of the trusted flow between consecutive frames of (N, H, W)."""
    u, v, ok, *_ = consistent_flow(video, alpha)
    trusted = np.asarray(ok) > 0
    if not trusted.any():
        return np.zeros(2)
    return np.array([np.median(np.asarray(v)[trusted]), np.median(np.asarray(u)[trusted])])


def ray_search(guess: np.ndarray, key, held_miss) -> tuple[float, float]:
    """Of zero and RAY_SPEEDS_PX along the guess's direction, the velocity whose fit best
    predicts the held-out measurements (every speed: on a textured pan the misses short of
    the true speed were no lower than zero's)."""
    speed = float(np.hypot(*guess))
    candidates = [key((0.0, 0.0))]
    if speed > 0:
        candidates += [key(np.asarray(guess) / speed * s) for s in RAY_SPEEDS_PX]
    return min(candidates, key=held_miss)


def compass_search(best: tuple[float, float], key, held_miss) -> tuple[float, float]:
    """From `best`, a step on either axis wherever it predicts the held-out measurements
    better, COMPASS_STEPS_PX in turn, at most COMPASS_MOVES a step size: the first pass reads
    the direction only to within ~16 degrees (0.5 px off at 2 px a sub-frame), and a
    textured scene's held-out valley is narrow across the motion."""
    for step in COMPASS_STEPS_PX:
        for _ in range(COMPASS_MOVES):
            around = []
            for axis in (0, 1):
                for sign in (-1.0, 1.0):
                    point = list(best)
                    point[axis] += sign * step
                    around.append(key(point))
            nearest = min(around, key=held_miss)
            if held_miss(nearest) >= held_miss(best):
                break
            best = nearest
    return best


def search_velocity(
    make_op,
    y: jax.Array,
    held: np.ndarray,
    weight: float,
    start: float,
    guess: np.ndarray,
    total: Trace,
    iterations: int = SEARCH_ITERATIONS,
    gate=None,
) -> tuple[np.ndarray, float, jax.Array | None, list[list[float]], tuple[float, str] | None]:
    """The velocity of one image panning, each tried fitted to the kept measurements only and
    scored by its fit's prediction of the held-out ones: ray_search from the guess's direction,
    compass_search from there, then the vertex of the objectives' (objective()) parabola on
    each axis through the last stencil (+-REFINE_PX), kept if it predicts the held-out
    measurements better; there, the TV weight (`weight` times WEIGHT_FACTORS) that predicts
    them best, and the penalty a final fit takes: that TV or the smooth one at SMOOTH_FACTORS
    times ||A||^2, whichever predicts better. make_op(velocity, keep) builds the operator;
    each fit runs `iterations` FISTA iterations. Returns the velocity, the TV weight, its
    fit's prediction of every measurement, [vy, vx, TV weight, held-out miss, objective] of
    each TV fit, and the final fit's (weight, penalty). gate(velocity), if given, is asked
    after the ray search whether to go on; where it says no, the ray's best velocity returns
    with no prediction and final None."""
    keep = jnp.asarray(~held, y.dtype) * make_op(np.zeros(2), None).keep
    held_y = np.asarray(y, np.float64)[held]
    tried: dict[tuple, tuple[float, float, jax.Array]] = {}

    def key(velocity) -> tuple[float, float]:
        clipped = np.clip(np.asarray(velocity, np.float64), -MAX_SPEED_PX, MAX_SPEED_PX)
        return (round(float(clipped[0]), 2), round(float(clipped[1]), 2))

    def tried_at(velocity: tuple[float, float], tv: float = weight, penalty: str = "tv"):
        if (velocity, tv, penalty) not in tried:
            op = make_op(np.asarray(velocity), keep)
            x0, trace = fit(op, y, tv, start, iterations, penalty)
            total.absorb(trace)
            prediction = make_op(np.asarray(velocity), None).forward(x0)
            miss = np.asarray(prediction, np.float64)[held] - held_y
            held_miss = float(np.sum(miss**2)) if np.isfinite(miss).all() else np.inf
            value = objective(op, x0, y, tv, penalty)
            tried[velocity, tv, penalty] = (held_miss, value, prediction)
        return tried[velocity, tv, penalty]

    def held_miss(velocity) -> float:
        return tried_at(velocity)[0]

    def objective_at(velocity) -> float:
        return tried_at(velocity)[1]

    best = ray_search(guess, key, held_miss)
    if gate is not None and not gate(best):
        return np.asarray(best), weight, None, _curve(tried), None
    best = compass_search(best, key, held_miss)
    # the objective is smooth near the truth where the held-out misses are noisy: the vertex
    # of its parabola on each axis through the last stencil, kept if it predicts the held-out
    # measurements better
    vertex = list(best)
    for axis in (0, 1):
        around = []
        for offset in (-REFINE_PX, 0.0, REFINE_PX):
            point = list(best)
            point[axis] += offset
            around.append(key(point))
        low, mid, high = (objective_at(v) for v in around)
        curvature = low - 2 * mid + high
        shift = REFINE_PX * (low - high) / (2 * curvature) if curvature > 0 else 0.0
        vertex[axis] += float(np.clip(shift, -REFINE_PX, REFINE_PX))
    if held_miss(key(vertex)) < held_miss(best):
        best = key(vertex)
    # the TV weight at the velocity found: the one whose fit predicts best of WEIGHT_FACTORS
    # times `weight`; that fit is the candidate's prediction
    chosen = min((weight * f for f in WEIGHT_FACTORS), key=lambda tv: tried_at(best, tv)[0])
    # and the penalty its final fit takes, if the candidate wins: the best predicting of that
    # and the smooth one at SMOOTH_FACTORS times ||A||^2. Only then: with the smooth penalty
    # in the verdict a smooth field shifted by a wrong velocity predicted nearly as well as
    # the still one (p2c2, a still smooth scene at 2 % noise: the search's (-0.19, -1.08)
    # beat the flow pipeline's held-out misses with it and lost 11 dB)
    data_curvature = make_op(best, keep).norm_squared(POWER_ITERATIONS)
    options = [(chosen, "tv")] + [(round(f * data_curvature, 4), "smooth") for f in SMOOTH_FACTORS]
    final = min(options, key=lambda option: tried_at(best, *option)[0])
    return np.asarray(best), chosen, tried_at(best, chosen)[2], _curve(tried), final


def _curve(tried: dict) -> list[list[float]]:
    """[vy, vx, TV weight, held-out miss, objective] of each TV fit tried."""
    return [
        [vy, vx, tv, miss, value]
        for ((vy, vx), tv, kind), (miss, value, _) in tried.items()
        if kind == "tv"
    ]


def candidate_report(velocity, guess, curve, weight, final, prediction) -> dict:
    """What a tried panning candidate reports, its prediction of every measurement with it
    (popped by the verdict)."""
    final_weight, penalty = final
    return {
        "tried": True,
        "prediction": prediction,
        "velocity_px": [float(v) for v in velocity],
        "flow_guess_px": [float(v) for v in guess],
        "search": curve,
        "weight": float(weight),
        "final_penalty": penalty,
        "final_weight": float(final_weight),
    }


SEARCH_SPLIT_SEED = HELD_OUT_SEED + 1


def searched_candidate(
    make_op, y, verdict_held: np.ndarray, fitted: np.ndarray, start: float, guess, total: Trace,
    iterations: int, gate=None,
) -> dict:  # fmt: skip
    """The panning candidate that a verdict on `verdict_held` judges: its velocity searched
    (search_velocity) on a second held-out tenth of the `fitted` measurements outside it, so
    that the velocity is not picked on the measurements that judge it; then fitted, with the
    penalty and weight the search chose, to all the fitted ones outside verdict_held.
    make_op(velocity, keep) builds the operator; candidate_report's fields. gate(velocity,
    verdict_keep), if given, may stop the search after its ray (search_velocity): then the
    report says "gated" and has no prediction."""
    kept = np.asarray(fitted, bool) & ~np.asarray(verdict_held, bool)
    verdict_keep = jnp.asarray(kept, y.dtype)
    rng = np.random.default_rng(SEARCH_SPLIT_SEED)
    search_held = (rng.random(y.shape) < HELD_OUT_FRACTION) & kept
    velocity, weight, _, curve, final = search_velocity(
        lambda v, keep: make_op(v, verdict_keep if keep is None else keep),
        y,
        search_held,
        TRANSLATION_WEIGHT,
        start,
        guess,
        total,
        iterations,
        None if gate is None else lambda v: gate(v, verdict_keep),
    )
    if final is None:
        return {"tried": True, "gated": True, "velocity_px": [float(v) for v in velocity],
                "flow_guess_px": [float(v) for v in guess], "search": curve}  # fmt: skip
    # the verdict judges the fit that would be used: the final penalty at its weight (TV's is
    # the search's weight). With the TV fit judged, three smooth pans of flexible_voxels' zoo
    # seeds 100, 11, 23, 31 and 40 (90 members) that the smooth fit reconstructs better were
    # refused (+5.29, +8.84, +3.08 dB; judged by their smooth fit +8.98, +9.86, +5.52)
    x0, trace = fit(make_op(velocity, verdict_keep), y, final[0], start, iterations, final[1])
    total.absorb(trace)
    prediction = make_op(velocity, jnp.ones(y.shape, y.dtype)).forward(x0)
    return candidate_report(velocity, guess, curve, weight, final, prediction)


def angle_deg(a, b) -> float:
    """The angle between two velocities in degrees; 180 where either is zero."""
    norms = float(np.linalg.norm(a) * np.linalg.norm(b))
    if norms == 0:
        return 180.0
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b) / norms, -1.0, 1.0))))


def translation_verdict(
    pan: dict,
    pipeline,
    pipeline_name: str,
    y,
    split,
    margin_se: float = 0.0,
    within_deg: float = 90.0,
) -> dict:
    """Whether one panning image replaces the pipeline's result (p2c2's flow pipeline,
    flexible_voxels' refined merge), each fitted without the held-out measurements: where it
    predicts them better (no margin asked: it is the simpler model, one image for all the
    sub-frames, so where both predict alike it is the one to keep; p2c2 on zoo seed 100: on
    its three members where it scored lower it gained 5.8-7.2 dB over the pipeline, on the
    still members it scored higher by 1.8-5.1 standard errors and would have lost up to
    4.7 dB); margin_se asks it to predict them better by that many standard errors, and
    within_deg a velocity within that many degrees of the first pass's flow."""
    if not pan["tried"]:
        return {"used": False, **pan}
    prediction = pan.pop("prediction")
    z = paired_z(held_out_squared(prediction, y, split), held_out_squared(pipeline, y, split))
    better = z < -margin_se
    verdict = "predicts" if better else "does not predict"
    asked = f", {-margin_se:+g} asked" if margin_se else ""
    reason = (
        f"one image panning at {pan['velocity_px']} px a sub-frame {verdict} the held-out "
        f"measurements better than {pipeline_name} ({z:+.2f} standard errors{asked})"
    )
    # A noisy capture can lead the search anywhere and still score well (more so where it
    # picked its velocity on the tenth the verdict scores, as p2c2 once did): a velocity
    # against the first pass's flow is that (zoo seed 11's slow noisy pan: found
    # (-0.15, -0.27) for (0, 0.4), -2.3 dB); within_deg asks a closer agreement
    angle = angle_deg(pan["velocity_px"], pan["flow_guess_px"])
    against = angle >= within_deg
    if against and better:
        reason += (
            f", but it points {angle:.0f} degrees off the first pass's flow (under "
            f"{within_deg:g} asked), so the pipeline is kept"
        )
    return {"used": bool(better and not against), "z": float(z), "reason": reason, **pan}
