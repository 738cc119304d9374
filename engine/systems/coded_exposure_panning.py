"""coded_exposure's panning candidate: the whole scene one image moving at one velocity (a
camera panning over a still scene), tried in the quality mode on one snapshot.

Then sub-frame t is one image x0 shifted by v (t - (T - 1) / 2) px, and the unknowns are x0
alone (its canvas padded by the largest travel): the snapshot's H W measurements determine
H W + a margin unknowns instead of T H W. It is P2C2's global-translation model at spatial
factor 1 (engine.operators.p2c2.GlobalTranslation), and p2c2_translation finds its velocity:
from the flow of the quality mode's first GAP-TV video, each velocity tried fitted to the
measurements that neither hold-out keeps back and scored on a second held-out tenth, then the
penalty (TV or quadratic smoothness) and its weight the same way. At the velocity found it is
fitted without the start choice's held-out tenth (coded_exposure_start) and judged twice:
1. against the chosen GAP start's prediction of that tenth, by SIGNIFICANCE_SE standard
   errors (the start is the quality mode before its non-local rounds, which improve on it);
2. only then, against the quality mode itself (the non-local rounds run from that start on the
   kept measurements), by SIGNIFICANCE_SE too. Without it a noise-free smooth pan of zoo seed
   11 lost 9.8 dB (+34.41 -> +24.61 over the held reading; the quality mode predicted better
   by 5.4 standard errors); with no margin there, SCI Traffic's last two snapshots (cars
   crossing a still road, read as a pan at z -1.04 and -0.46) lost 5.2 and 5.3 dB. Where z
   leans to the pan by less than that, the pan is still taken if it explains the measurements
   it was fitted to within EXPLAINS_MISFIT of their norm, which Traffic's cars do not.
On zoo seeds 100, 11, 23, 77 and 31 (18 members each, 48 x 48) it replaced the quality mode on
14 of the 30 pans, +1.3 to +14.1 dB each (+5.20 -> +19.28, +1.98 -> +9.83, +0.37 -> +4.65,
...; with no margin on the second verdict, 20, and the six more gained +1.9 to +5.2), no
member lower; none of the crossing objects or of the SCI scenes under their first mask (Drop
reached the second verdict and lost it at z +8.4). It costs 8 FISTA fits on the hold-out's
window where the ray's gate stops it, 25-30 and a non-local run where it does not (SCI, 256 x
256: +3 to +11 s a snapshot over the quality mode's 9 s here; 48 x 48: 1-2 s).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from engine.auto.holdout import SIGNIFICANCE_SE, HeldOut, held_out_squared, paired_z
from engine.operators.p2c2 import GlobalTranslation
from engine.solvers.driver import Trace
from engine.systems import p2c2_translation as translation

FLOW_ALPHA = 0.2  # the flow's smoothness on the [0, 1] scale: p2c2's, not fitted here
# p2c2's count for the search's fits and the verdict's: at 50 two pans of zoo seed 100 ended
# 0.25-0.5 px off and lost 2.6-2.8 dB of their gain
FIT_ITERATIONS = translation.SEARCH_ITERATIONS
# The search's ray (zero and six speeds along the first pass's flow) takes 7 of its 25-30
# fits; where at its best velocity a pan predicts the verdict's tenth worse than the start by
# GATE_Z standard errors, it is searched no further. A cost gate: on the SCI scenes (256 x
# 256, fits on the central 128 x 128), none a pan, the full search cost 8-12 s a snapshot
# against the quality mode's 9; their ray points scored z +2.2 (Drop, searched on), +4.6 and
# +7.6; the 22 pans of zoo seeds 100, 11, 23, 77 and 31 that the candidate wins -6.8 to +2.5
# (at 0, six of them lost their gain of +1.3 to +14)
GATE_Z = 3.0
# The second verdict's other way in. The held-out tenth barely separates a true pan from the
# quality mode, which predicts a held-out measurement from its neighbours well even where its
# video is wrong: on zoo seeds 31, 100 and 11 (48 x 48, T = 8) seven pans that the panning
# image reconstructs 0.8 to 6.7 dB better than the quality mode scored z -0.25 to -1.96
# against it, and SCI Traffic's cars crossing a still road (the first mask's last two
# snapshots, the second mask's last), read as pans that lose 2-5 dB, z -0.46 to -1.10; nor
# does the ratio of their held-out errors separate them (0.55-0.96 against 0.91-0.96). How
# well the one panning image explains the measurements it was fitted to does: ||A x - y|| /
# ||y|| 0.007 to 0.016 on those seven, 0.034 to 0.048 on Traffic's (on the verdict's window).
# Where z leans to the pan (below 0) and that misfit is at most this, the pan is used. It
# leaves a 1.7x margin below Traffic's; a crossing object that the pan explains at 0.025 and
# reconstructs +0.85 dB better (seed 11) stays with the quality mode, and so does a noisier
# capture, whose misfit holds its noise (up to 0.025 at 2 %): for them the held-out rule alone
EXPLAINS_MISFIT = 0.02


def panning_operator(mask, keep, velocity) -> GlobalTranslation:
    """One image moving at `velocity` through one snapshot's code; `keep` (1, H, W) says
    which measurements it fits."""
    return GlobalTranslation(
        mask, keep, velocity, snapshots=1, factor=1, pad=translation.canvas_pad(mask.shape[0])
    )


def _start_level(mask, y, keep) -> float:
    """A flat canvas at the mean reading (measurement / code sum) of the kept measurements."""
    kept = np.asarray(keep, bool)[0]
    if not kept.any():
        return 0.0
    code_sum = float(np.mean(np.asarray(jnp.sum(mask, axis=0))[kept]))
    return float(np.mean(np.asarray(y)[0][kept])) / max(code_sum, 1e-12)


def not_tried(reason: str) -> dict:
    return {"used": False, "tried": False, "reason": f"not tried: {reason}"}


def gated_search(
    make_op, y, split: HeldOut, reference_squared: np.ndarray, guess, start_of, total: Trace,
    who: str,
) -> dict:  # fmt: skip
    """The search for one panning image on `split` (p2c2_translation.searched_candidate), from
    the flow `guess` that `who` (the first pass, the colour GAP) reads: not tried where that
    flow is under MIN_FLOW_PX; stopped after its ray where the ray's best velocity, fitted as
    the verdict's fit is, predicts the verdict's tenth worse than `reference_squared` (the
    reference's held-out squared errors) by GATE_Z standard errors (gate_z in the report).
    make_op(velocity, keep) builds the operator, start_of(fitted) the fits' flat start."""
    read = float(np.hypot(*guess))
    if read < translation.MIN_FLOW_PX:
        return {
            **not_tried(
                f"{who}'s median flow is {read:.3f} px a sub-frame, below "
                f"{translation.MIN_FLOW_PX:g} (no panning to read)"
            ),
            "flow_guess_px": [float(v) for v in guess],
        }
    fitted = np.asarray(split.fit_terms) == 1
    start = start_of(fitted)
    gated = {}

    def promising(velocity, keep) -> bool:
        x0, trace = translation.fit(
            make_op(velocity, keep), y, translation.TRANSLATION_WEIGHT, start, FIT_ITERATIONS
        )
        total.absorb(trace)
        prediction = make_op(velocity, jnp.ones(y.shape, y.dtype)).forward(x0)
        gated["z"] = paired_z(held_out_squared(prediction, y, split), reference_squared)
        return gated["z"] < GATE_Z

    pan = translation.searched_candidate(
        make_op, y, split.held, fitted, start, guess, total, FIT_ITERATIONS, promising
    )
    return {**pan, "gate_z": float(gated["z"])}


def candidate(
    mask, y, split: HeldOut, first: jnp.ndarray, start_squared: np.ndarray, total: Trace
) -> dict:
    """The panning candidate on the start choice's split (mask (T, H, W) and y (1, H, W) on
    the hold-out's window; first: GAP-TV's video there, whose flow is the search's first
    guess), gated against the chosen start: its velocity, penalty and prediction of every
    measurement, and what the report says of it."""
    _, h, w = mask.shape
    guess = translation.flow_velocity(jnp.reshape(first, (-1, h, w)), FLOW_ALPHA)
    return gated_search(
        lambda v, keep: panning_operator(mask, keep, v),
        y,
        split,
        start_squared,
        guess,
        lambda fitted: _start_level(mask, y, fitted),
        total,
        "the first pass",
    )


def verdict(
    pan: dict, reference_squared: np.ndarray, y, split: HeldOut, image: str, reference: str,
    flow_owner: str, kept: str,
) -> dict:  # fmt: skip
    """The candidate's held-out squared errors against a reference's (`reference`: its name in
    the sentences), below -SIGNIFICANCE_SE standard errors, and its velocity not against the
    flow that `flow_owner` read (`kept` is what stays where it is); the candidate's squared
    errors in the report for a further verdict. `image` names the candidate ("image",
    "colour image")."""
    if not pan["tried"]:
        return pan
    if pan.get("gated"):
        reason = (
            f"the search stopped after its ray: at {pan['velocity_px']} px a sub-frame one "
            f"panning {image} predicted the held-out measurements no better than {reference} "
            f"({pan['gate_z']:+.2f} standard errors)"
        )
        return {**pan, "used": False, "reason": reason}
    prediction = pan.pop("prediction")
    squared = held_out_squared(prediction, y, split)
    pan["fitted_misfit"] = fitted_misfit(prediction, y, split)
    z = paired_z(squared, reference_squared)
    better = z < -SIGNIFICANCE_SE
    said = "predicts" if better else "does not predict"
    reason = (
        f"one {image} panning at {pan['velocity_px']} px a sub-frame {said} the held-out "
        f"measurements better than {reference} by {SIGNIFICANCE_SE:g} standard errors "
        f"({z:+.2f})"
    )
    # as p2c2_translation.translation_verdict: a search led by noise can end anywhere
    against = float(np.dot(pan["velocity_px"], pan["flow_guess_px"])) <= 0
    if against and better:
        reason += f", but it points against {flow_owner}'s flow, so {kept} is kept"
    used = bool(better and not against)
    return {**pan, "used": used, "z": float(z), "reason": reason, "squared": squared}


def against_start(pan: dict, start_squared: np.ndarray, y, split: HeldOut, start: str) -> dict:
    """The first verdict: the candidate against the chosen start."""
    return verdict(
        pan, start_squared, y, split, "image", f"the {start} start", "the first pass",
        "the quality mode",
    )  # fmt: skip


def fitted_misfit(prediction, y, split: HeldOut) -> float:
    """||A x - y|| / ||y|| over the measurements the candidate was fitted to (the linear ones
    that the hold-out keeps)."""
    fitted = np.asarray(split.fit_terms) == 1
    miss = np.asarray(prediction, np.float64)[fitted] - np.asarray(y, np.float64)[fitted]
    norm = float(np.linalg.norm(np.asarray(y, np.float64)[fitted]))
    return float(np.linalg.norm(miss) / norm) if norm > 0 else float("inf")


def against_quality(pan: dict, quality_prediction, y, split: HeldOut) -> dict:
    """The second verdict: against the quality mode's own hold-out fit, by SIGNIFICANCE_SE
    standard errors too; or, where the held-out tenth cannot tell them apart but leans to the
    pan, the pan explaining the measurements it was fitted to within EXPLAINS_MISFIT."""
    squared = held_out_squared(quality_prediction, y, split)
    z = paired_z(pan.pop("squared"), squared)
    better = z < -SIGNIFICANCE_SE
    explains = bool(z < 0 and pan["fitted_misfit"] <= EXPLAINS_MISFIT)
    said = "and" if better else "but not"
    reason = (
        f"{pan['reason']}, {said} than the quality mode itself by as many (its non-local "
        f"rounds on the same measurements: {z:+.2f})"
    )
    if explains and not better:
        reason += (
            f"; it leans to the pan, and the pan explains the measurements it was fitted to "
            f"within {pan['fitted_misfit']:.4f} of their norm (at most {EXPLAINS_MISFIT:g}: a "
            f"scene that only partly pans is explained worse), so the pan is used"
        )
    used = bool(better or explains)
    return {**pan, "used": used, "z_against_quality": float(z), "reason": reason}


def reconstruct(mask, y, pan: dict, data_terms=None) -> tuple[jnp.ndarray, Trace]:
    """The panning image fitted to every linear measurement: its video (T, H, W)."""
    linear = np.ones(y.shape, bool) if data_terms is None else np.asarray(data_terms) == 1
    op = panning_operator(mask, jnp.asarray(linear, y.dtype), np.asarray(pan["velocity_px"]))
    x0, trace = translation.fit(
        op,
        y,
        pan["final_weight"],
        _start_level(mask, y, linear),
        translation.FISTA_ITERATIONS,
        pan["final_penalty"],
    )
    return op.video(x0).reshape(mask.shape), trace


def panning_report(pans: list[dict]) -> dict:
    """One snapshot's report as it is; several: which were replaced, and each one's."""
    if len(pans) == 1:
        return pans[0]
    replaced = [k for k, pan in enumerate(pans) if pan["used"]]
    reason = f"each of the {len(pans)} snapshots tried alone: " + (
        f"snapshots {replaced} replaced by one panning image each" if replaced else "none replaced"
    )
    return {
        "used": bool(replaced),
        "tried": any(pan.get("tried") for pan in pans),
        "replaced_snapshots": replaced,
        "reason": reason,
        "snapshots": pans,
    }
