"""coded_exposure with `model.bayer`: the panning candidate, one colour image moving at one
velocity (a camera panning over a still scene), tried on each moving snapshot alone.

As coded_exposure_panning for a monochrome sensor: sub-frame t is one image x0 shifted by
v (t - (T - 1) / 2) px, so the snapshot determines 3 (H W + a margin) unknowns instead of
3 T H W; each pixel sees x0 through its own colour filter (engine.operators.p2c2.
ColourTranslation). x0 lives on engine.colour.scaled_opponent's basis, so that
p2c2_translation's fits (TV, or a quadratic smoothness penalty, on each coordinate alone) weigh
luminance and chroma as the colour GAP's 3-D TV does (chroma twice): with the true velocity,
TV on R, G and B each alone fitted colour seeds 0-5 (scenes.colour, 64 x 64) 3.4 to 8.3 dB worse
than on the opponent basis.

The velocity is searched from the flow of the colour pipeline's luminance (p2c2_translation.
searched_candidate: each velocity tried fitted without two held-out tenths and scored on one of
them, then the penalty and weight the same way), and the pan replaces the pipeline where it
predicts the other tenth (held_out_split, which neither fit saw) better by SIGNIFICANCE_SE
standard errors. On a frame larger than WINDOW_PX a side, the search and the verdict run on the
central window (its corner on a whole Bayer cell), the pan's final fit on the whole frame.

On 18 colour pans (seeds 10-15 and 24-35, 64 x 64, 0.5-2 px a sub-frame, 0 and 1 % noise) it
replaced the GAP on 16, +2.9 to +11.8 dB (median +6.3 over all 18); on 20 colour objects crossing
a still photograph on 2 (+1.4, +5.8 dB), none lower (`python -m bench colour_pan`). A moving
64 x 64 snapshot costs 7.8 s against the GAP's 0.8 (25-30 fits where the gate lets it search).
"""

from __future__ import annotations

import time

import jax.numpy as jnp
import numpy as np

from engine.auto.holdout import HeldOut
from engine.colour import scaled_opponent
from engine.operators.p2c2 import ColourTranslation
from engine.solvers.driver import Trace
from engine.systems import p2c2_translation as translation
from engine.systems.coded_exposure_panning import FLOW_ALPHA, gated_search, verdict
from engine.systems.coded_exposure_start import WINDOW_PX


def panning_operator(mask, colours, keep, velocity) -> ColourTranslation:
    """One colour image moving at `velocity` through one snapshot's code and filters (colours
    (H, W)); `keep` (1, H, W) says which measurements it fits."""
    pad = translation.canvas_pad(mask.shape[0])
    return ColourTranslation(mask, colours, keep, velocity, pad, scaled_opponent())


def sensor_window(shape: tuple[int, ...]) -> tuple[slice, slice]:
    """The central window of (..., H, W) frames, at most WINDOW_PX a side, its corner on a whole
    2 x 2 Bayer cell (coded_exposure_start.central_window's could start on an odd pixel and so
    read the mosaic's colours shifted)."""

    def centred(n: int) -> slice:
        side = min(n, WINDOW_PX)
        first = (n - side) // 2 // 2 * 2
        return slice(first, first + side)

    return centred(shape[-2]), centred(shape[-1])


def start_canvas(mask, y, keep) -> np.ndarray:
    """A flat grey canvas (3, 1, 1) on the scaled opponent basis at the mean reading
    (measurement / code sum) of the kept measurements."""
    kept = np.asarray(keep, bool)[0]
    grey = 0.0
    if kept.any():
        code = np.asarray(jnp.sum(mask, axis=0))
        grey = float(np.mean(np.asarray(y)[0][kept])) / max(float(np.mean(code[kept])), 1e-12)
    # grey in every colour is luminance sqrt(3) grey and no chroma
    return np.array([np.sqrt(3.0) * grey, 0.0, 0.0]).reshape(3, 1, 1)


def luminance(video: jnp.ndarray) -> jnp.ndarray:
    """An RGB video (T, H, W, 3) -> its mean over colours (T, H, W)."""
    return jnp.mean(jnp.asarray(video), axis=-1)


def candidate(
    mask, colours, y, split: HeldOut, pipeline_squared: np.ndarray, first_video, name: str,
    total: Trace,
) -> dict:  # fmt: skip
    """The panning candidate on one snapshot's window (mask (T, H, W), colours (H, W), y
    (1, H, W), split its held-out tenth; pipeline_squared: the colour pipeline's held-out
    squared errors, fitted without that tenth; first_video (T, H, W, 3) the pipeline's video,
    whose luminance's flow is the search's first guess), searched and judged against the
    pipeline (`name` in the report's sentences); the report, and where it is used the velocity
    and penalty that reconstruct() fits with. Its times go to `total`."""
    t0 = time.perf_counter()
    guess = translation.flow_velocity(luminance(first_video), FLOW_ALPHA)
    search = Trace(solver="panning_search")
    pan = gated_search(
        lambda velocity, keep: panning_operator(mask, colours, keep, velocity),
        y,
        split,
        pipeline_squared,
        guess,
        lambda fitted: start_canvas(mask, y, fitted),
        search,
        f"the {name}",
    )
    if not pan["tried"]:
        return pan
    pan = verdict(pan, pipeline_squared, y, split, "colour image", *[f"the {name}"] * 3)
    pan.pop("squared", None)
    total.compile_s += search.compile_s
    total.solve_s += time.perf_counter() - t0 - search.compile_s
    return pan


def reconstruct(mask, colours, y, pan: dict, terms=None) -> tuple[np.ndarray, Trace]:
    """The panning colour image fitted to every linear measurement: its video (T, H, W, 3)."""
    linear = np.ones(y.shape, bool) if terms is None else np.asarray(terms) == 1
    keep = jnp.asarray(linear, y.dtype)
    velocity = np.asarray(pan["velocity_px"])
    op = panning_operator(jnp.asarray(mask), colours, keep, velocity)
    x0, trace = translation.fit(
        op,
        y,
        pan["final_weight"],
        start_canvas(mask, y, linear),
        translation.FISTA_ITERATIONS,
        pan["final_penalty"],
    )
    return np.asarray(op.video(x0))[0], trace


def stop_reason(pan: dict, trace: Trace) -> str:
    penalty = "TV" if pan["final_penalty"] == "tv" else "a quadratic smoothness penalty"
    return (
        f"one colour image panning at {pan['velocity_px']} px a sub-frame, {penalty} on its "
        f"luminance and chroma, FISTA, {trace.iterations} iterations"
    )


def model_fields(pan: dict) -> dict:
    """The report's prior, solver and weight where the pan replaced the colour pipeline."""
    penalty = "tv" if pan["final_penalty"] == "tv" else "quadratic smoothness"
    return {
        "prior": f"global_translation_colour_{penalty.replace(' ', '_')}",
        "prior_reason": (
            "one colour image panning at one velocity predicted the held-out measurements "
            f"better than the colour pipeline (global_translation); {penalty} on its luminance "
            "and chroma coordinates (chroma weighted twice)"
        ),
        "solver": "fista",
        "solver_reason": "FISTA on the panning image (step from power iteration)",
        "weight": pan["final_weight"],
        "weight_reason": "chosen with the velocity by the search's held-out tenth",
    }


def why_not_tried(quality: str, given_weight: bool, budget: bool) -> str | None:
    """Why the candidate is not tried on this job, or None where it is."""
    if quality == "fast":
        return "recon.quality fast is the colour pipeline alone"
    if given_weight:
        return "recon.weight given: it is the colour GAP's"
    if budget:
        return "a time budget: the colour pipeline spends it"
    return None
