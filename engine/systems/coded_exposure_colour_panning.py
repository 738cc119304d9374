"""coded_exposure with `model.bayer`: the panning candidate, one colour image moving at one
velocity (a camera panning over a still scene), tried on one snapshot under recon.prior auto.

As coded_exposure_panning for a monochrome sensor: sub-frame t is one image x0 shifted by
v (t - (T - 1) / 2) px, so the snapshot's H W measurements determine 3 (H W + a margin)
unknowns instead of 3 T H W; each pixel sees x0 through its own colour filter
(engine.operators.p2c2.ColourTranslation). x0 lives on engine.colour.scaled_opponent's basis,
so that p2c2_translation's fits (TV, or a quadratic smoothness penalty, on each coordinate
alone) weigh luminance and chroma as the colour GAP's 3-D TV does (chroma twice): with the true
velocity, TV on R, G and B each alone fitted colour seeds 0-5 (scenes.colour, 64 x 64) 3.4 to
8.3 dB worse than on the opponent basis.

The velocity is searched from the flow of the colour GAP's luminance (p2c2_translation.
searched_candidate: each velocity tried fitted without two held-out tenths and scored on one
of them, then the penalty and weight the same way), and the pan replaces the colour GAP where
it predicts the other tenth (held_out_split, which neither fit saw) better by SIGNIFICANCE_SE
standard errors. On a frame larger than the start choice's window (coded_exposure_start.
central_window) the search and the verdict run on that central window, the pan's final fit on
the whole frame.
"""

from __future__ import annotations

import time

import jax.numpy as jnp
import numpy as np

from engine.auto.holdout import SIGNIFICANCE_SE, held_out_split, held_out_squared, paired_z
from engine.colour import colour_mask, scaled_opponent
from engine.operators import CodedExposure
from engine.operators.p2c2 import ColourTranslation
from engine.solvers import gap_denoise
from engine.solvers.driver import Trace
from engine.systems import p2c2_translation as translation
from engine.systems.coded_exposure_panning import FIT_ITERATIONS, FLOW_ALPHA, GATE_Z, not_tried
from engine.systems.coded_exposure_start import central_window


def panning_operator(mask, colours, keep, velocity) -> ColourTranslation:
    """One colour image moving at `velocity` through one snapshot's code and filters; `keep`
    (1, H, W) says which measurements it fits."""
    pad = translation.canvas_pad(mask.shape[0])
    return ColourTranslation(mask, colours, keep, velocity, pad, scaled_opponent())


def start_canvas(mask, y, keep) -> np.ndarray:
    """A flat grey canvas (3, 1, 1) on the scaled opponent basis at the mean reading
    (measurement / code sum) of the kept measurements."""
    kept = np.asarray(keep, bool)[0]
    grey = 0.0
    if kept.any():
        code_sum = float(np.mean(np.asarray(jnp.sum(mask, axis=0))[kept]))
        grey = float(np.mean(np.asarray(y)[0][kept])) / max(code_sum, 1e-12)
    # grey in every colour is luminance sqrt(3) grey and no chroma
    return np.array([np.sqrt(3.0) * grey, 0.0, 0.0]).reshape(3, 1, 1)


def _luminance(x: jnp.ndarray, frames: int) -> jnp.ndarray:
    """The colour GAP's x (3T, H, W), laid out (sub-frame, colour) -> its mean over colours."""
    return jnp.mean(jnp.reshape(x, (frames, 3, *x.shape[-2:])), axis=1)


def _gap(mask, pattern, y, terms, weight, settings) -> tuple[jnp.ndarray, jnp.ndarray]:
    """The colour GAP (coded_exposure_colour's settings: denoiser, inner, iterations) fitted
    to the measurements `terms` keeps: its x and its prediction of every measurement."""
    op = CodedExposure(jnp.asarray(colour_mask(np.asarray(mask), pattern)), snapshots=1)
    denoiser, inner, iterations = settings
    x, _ = gap_denoise(op, y, denoiser, weight, inner, max_iter=iterations, terms=terms)
    return x, op.forward(x)


def candidate(mask, colours, pattern: str, y, terms, weight: float, settings, total: Trace) -> dict:
    """The panning candidate for one colour snapshot (mask (T, H, W) with the drift applied,
    colours (H, W) its filters, y (1, H, W) on the internal scale, terms its data terms or
    None), searched and judged on the central window; the report, and where it is used the
    velocity and penalty that reconstruct() fits with."""
    t0 = time.perf_counter()
    window = central_window(y.shape)
    w_mask = jnp.asarray(mask)[(slice(None), *window)]
    w_y = y[(slice(None), *window)]
    w_colours = np.asarray(colours)[window]
    w_terms = None if terms is None else jnp.asarray(terms)[(slice(None), *window)]
    split = held_out_split(w_y, w_terms)
    gap_x, gap_prediction = _gap(w_mask, pattern, w_y, split.fit_terms, weight, settings)
    gap_squared = held_out_squared(gap_prediction, w_y, split)
    guess = translation.flow_velocity(_luminance(gap_x, mask.shape[0]), FLOW_ALPHA)
    read = float(np.hypot(*guess))
    if read < translation.MIN_FLOW_PX:
        return {
            **not_tried(
                f"the colour GAP's median flow is {read:.3f} px a sub-frame, below "
                f"{translation.MIN_FLOW_PX:g} (no panning to read)"
            ),
            "flow_guess_px": [float(v) for v in guess],
        }
    fitted = np.asarray(split.fit_terms) == 1
    start = start_canvas(w_mask, w_y, fitted)
    search = Trace(solver="panning_search")
    gated = {}

    def make_op(velocity, keep):
        return panning_operator(w_mask, w_colours, keep, velocity)

    def promising(velocity, keep) -> bool:
        # as coded_exposure_panning: the ray's best velocity fitted as the verdict's fit is,
        # searched no further where it predicts the verdict's tenth worse than the colour GAP
        # by GATE_Z standard errors
        x0, trace = translation.fit(
            make_op(velocity, keep), w_y, translation.TRANSLATION_WEIGHT, start, FIT_ITERATIONS
        )
        search.absorb(trace)
        prediction = make_op(velocity, jnp.ones(w_y.shape, w_y.dtype)).forward(x0)
        gated["z"] = paired_z(held_out_squared(prediction, w_y, split), gap_squared)
        return gated["z"] < GATE_Z

    pan = translation.searched_candidate(
        make_op, w_y, split.held, fitted, start, guess, search, FIT_ITERATIONS, promising
    )
    pan = {**pan, "gate_z": float(gated["z"])}
    pan = _verdict(pan, gap_squared, w_y, split)
    total.compile_s += search.compile_s
    total.solve_s += time.perf_counter() - t0 - search.compile_s
    return pan


def _verdict(pan: dict, gap_squared: np.ndarray, y, split) -> dict:
    """Whether the pan's held-out squared errors are below the colour GAP's by
    SIGNIFICANCE_SE standard errors (and its velocity not against the GAP's flow)."""
    if pan.get("gated"):
        reason = (
            f"the search stopped after its ray: at {pan['velocity_px']} px a sub-frame one "
            "panning colour image predicted the held-out measurements no better than the "
            f"colour GAP ({pan['gate_z']:+.2f} standard errors)"
        )
        return {**pan, "used": False, "reason": reason}
    z = paired_z(held_out_squared(pan.pop("prediction"), y, split), gap_squared)
    better = z < -SIGNIFICANCE_SE
    said = "predicts" if better else "does not predict"
    reason = (
        f"one colour image panning at {pan['velocity_px']} px a sub-frame {said} the "
        f"held-out measurements better than the colour GAP by {SIGNIFICANCE_SE:g} standard "
        f"errors ({z:+.2f})"
    )
    # as coded_exposure_panning.against_start: a search led by noise can end anywhere
    against = float(np.dot(pan["velocity_px"], pan["flow_guess_px"])) <= 0
    if against and better:
        reason += ", but it points against the colour GAP's flow, so the colour GAP is kept"
    return {**pan, "used": bool(better and not against), "z": float(z), "reason": reason}


def reconstruct(mask, colours, y, pan: dict, terms=None) -> tuple[np.ndarray, Trace]:
    """The panning colour image fitted to every linear measurement: its video (T, H, W, 3)."""
    linear = np.ones(y.shape, bool) if terms is None else np.asarray(terms) == 1
    keep = jnp.asarray(linear, y.dtype)
    op = panning_operator(jnp.asarray(mask), colours, keep, np.asarray(pan["velocity_px"]))
    x0, trace = translation.fit(
        op,
        y,
        pan["final_weight"],
        start_canvas(mask, y, linear),
        translation.FISTA_ITERATIONS,
        pan["final_penalty"],
    )
    return np.asarray(op.video(x0))[0], trace
