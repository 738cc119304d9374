"""A random tenth of a capture's linear measurements held out, to score a choice by how well a
fit to the rest predicts them (coded_exposure's start, p2c2's iterations)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

HELD_OUT_FRACTION = 0.1  # not tuned: as single_pixel's weight hold-out (every 10th)
HELD_OUT_SEED = 0


class HeldOut(NamedTuple):
    held: np.ndarray  # bool, y's shape: the held-out measurements
    fit_terms: jax.Array  # the data terms with those left out (0), for the fits
    weights: jax.Array  # 1 on the held-out measurements, for the score

    @property
    def count(self) -> int:
        return int(np.count_nonzero(self.held))


def held_out_split(y: jax.Array, data_terms=None) -> HeldOut:
    """Hold out a random HELD_OUT_FRACTION of y's linear measurements (data_terms == 1; None:
    all are linear), the same ones for every candidate scored on this capture."""
    terms = np.ones(y.shape, np.float32) if data_terms is None else np.asarray(data_terms)
    rng = np.random.default_rng(HELD_OUT_SEED)
    held = (rng.random(y.shape) < HELD_OUT_FRACTION) & (terms == 1)
    fit_terms = jnp.asarray(np.where(held, 0, terms), y.dtype)
    return HeldOut(held, fit_terms, jnp.asarray(held, y.dtype))


SIGNIFICANCE_SE = 2.0  # standard errors: a conventional two-sided 95 %, not tuned


class HeldOutChoice(NamedTuple):
    chosen: str
    scores: dict[str, float]  # relative misfit on the held-out measurements
    reason: str


def paired_z(candidate, default) -> float:
    """The mean of the paired differences candidate - default (squared errors, one per
    measurement or pixel) in standard errors of that mean: below -SIGNIFICANCE_SE, the
    candidate predicts better beyond the noise. With no spread (or one difference) the sign
    alone, as +-inf or 0."""
    diff = np.ravel(np.asarray(candidate, np.float64) - np.asarray(default, np.float64))
    mean = float(diff.mean()) if diff.size else 0.0
    se = float(np.std(diff, ddof=1) / np.sqrt(diff.size)) if diff.size > 1 else 0.0
    if se > 0:
        return mean / se
    return float(np.sign(mean) * np.inf) if mean else 0.0


def held_out_squared(prediction, y, split: HeldOut) -> np.ndarray:
    """The squared misses of a prediction on the held-out measurements, one per measurement."""
    held = split.held
    return (np.asarray(prediction, np.float64)[held] - np.asarray(y, np.float64)[held]) ** 2


def choose_over_default(
    predictions: dict[str, jax.Array], y: jax.Array, split: HeldOut, default: str
) -> HeldOutChoice:
    """The candidate whose prediction of the held-out measurements is best, if it beats the
    default's by more than SIGNIFICANCE_SE standard errors of the paired difference in squared
    error (measurement by measurement); else the default. A tenth of a small noisy capture is
    a few hundred measurements, whose noise alone can order candidates that differ by less
    than it: then the default stands."""
    held = split.held
    reference = float(np.sqrt(np.sum(np.asarray(y)[held] ** 2)))
    squared = {name: held_out_squared(p, y, split) for name, p in predictions.items()}
    failed = [name for name, sq in squared.items() if not np.isfinite(sq).all()]
    squared = {name: sq for name, sq in squared.items() if name not in failed}
    note = f"; {', '.join(failed)}: not finite, left out" if failed else ""
    scores = {
        name: float(np.sqrt(sq.sum())) / max(reference, 1e-30) for name, sq in squared.items()
    }
    if default in failed:  # no reference to test against: the best finite one, if any
        if not scores:
            return HeldOutChoice(default, {}, "every candidate's fit was not finite" + note)
        chosen = min(scores, key=scores.get)
        return HeldOutChoice(chosen, scores, f"{chosen}: the best finite candidate{note}")
    significant = {
        name: scores[name]
        for name, sq in squared.items()
        if name != default and paired_z(sq, squared[default]) < -SIGNIFICANCE_SE
    }
    if not significant:
        best = min(scores, key=scores.get)
        why = (
            f"{default} (the default): no candidate predicts the held-out measurements better "
            f"by more than {SIGNIFICANCE_SE:g} standard errors"
            + ("" if best == default else f" ({best} scored lower, within the noise)")
            + note
        )
        return HeldOutChoice(default, scores, why)
    chosen = min(significant, key=significant.get)
    why = (
        f"{chosen}: predicts the held-out measurements better than the default ({default}) by "
        f"more than {SIGNIFICANCE_SE:g} standard errors of the paired difference{note}"
    )
    return HeldOutChoice(chosen, scores, why)
