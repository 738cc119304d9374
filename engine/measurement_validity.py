"""Which measurements are linear. A sensor's bad pixels leave the data term; a clipped
(saturated) value leaves it as an equation and stays as a bound (the truth is at least the
clip level); the prior fills what they would have said.

`recon.saturation_level`: a number (in input units: measurements at or above it are clipped),
"auto" (a level is found when at least SATURATED_FRACTION of the values sit within
SATURATION_BAND of the largest; a real sensor's clipped pixels pile up at its full-well or ADC
maximum, a scene's brightest pixels do not), or null (off).
"""

from __future__ import annotations

import numpy as np

SATURATED_FRACTION = 1e-3  # of all measurements, from issue 16's definition
SATURATION_BAND = 5e-3  # of the largest value
# A floor on the count for small frames, where 0.1 % is one or two pixels and a scene's
# brightest spot alone could pass (not tuned: the smallest pile-up that is not chance).
SATURATED_MIN_COUNT = 8


def saturation_level(option: float | str | None, meas: np.ndarray) -> tuple[float | None, str]:
    """The level at or above which measurements are taken as clipped, and why."""
    if option is None:
        return None, "saturation_level null: every measurement is taken as linear"
    if option != "auto":
        return float(option), "given by recon.saturation_level"
    top = float(np.max(meas))
    if top <= 0:
        return None, "auto: the measurements are not positive anywhere; nothing is clipped"
    level = top * (1.0 - SATURATION_BAND)
    count = int(np.count_nonzero(meas >= level))
    need = max(SATURATED_MIN_COUNT, int(np.ceil(SATURATED_FRACTION * meas.size)))
    if count < need:
        return None, (
            f"auto: {count} measurements lie within {SATURATION_BAND:.1%} of the largest "
            f"({top:.6g}), fewer than {need} ({SATURATED_FRACTION:.1%} of them, at least "
            f"{SATURATED_MIN_COUNT}): not a clipped sensor"
        )
    return level, (
        f"auto: {count} measurements ({count / meas.size:.2%}) lie within "
        f"{SATURATION_BAND:.1%} of the largest ({top:.6g}): the sensor clipped there, so values "
        f"at or above {level:.6g} leave the data term"
    )


def data_terms_of(
    option: float | str | None, meas: np.ndarray, bad_pixels: np.ndarray | None
) -> tuple[np.ndarray, dict]:
    """Each measurement's data term, int8 of meas's shape (K, h, w): 1 linear, -1 clipped (the
    truth is at least the clip level: a one-sided constraint where the solver has one, left
    out otherwise), 0 left out (a bad pixel); and the report."""
    level, reason = saturation_level(option, meas)
    terms = np.ones(meas.shape, np.int8)
    if level is not None:
        terms[meas >= level] = -1
    saturated = int(np.count_nonzero(terms < 0))
    bad = 0
    if bad_pixels is not None:
        bad_pixels = np.asarray(bad_pixels).astype(bool)
        bad = int(np.count_nonzero(bad_pixels))
        terms[:, bad_pixels] = 0
    report = {
        "saturation_level": level,
        "saturation_reason": reason,
        "saturated_pixels": saturated,
        "bad_pixels": bad,
    }
    return terms, report


def excluded_warnings(report: dict) -> list[str]:
    """What the report's exclusions mean for the result, as sentences."""
    out = []
    if report["saturated_pixels"]:
        out.append(
            f"{report['saturated_pixels']} measurements are clipped (at or above "
            f"{report['saturation_level']:.6g}); each bounds the result from below, not fixing it."
        )
    if report["bad_pixels"]:
        out.append(f"{report['bad_pixels']} bad pixels left the data term.")
    return out
