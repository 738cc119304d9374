"""A colour snapshot's still test, and a still one's reading denoised before it is demosaicked.

The still test (coded_exposure_still.still_test) asks whether the reading's detail and level
follow the code's timing; on the whole mosaic neighbouring pixels are other colours, and that
detail hid the motion: colour seeds 10-29 (64 x 64, moving at 0.5-2 px a sub-frame) read as
still on 9 of 20, 0.5-1.9 dB below their video reconstruction. So each phase takes the test
on its own (one colour, a grey quarter-resolution snapshot) and their z-scores are pooled, sum
over the four / 2 (each a standard score under a still scene): the moving seeds then scored
+3.2 to +41, the still ones (seeds 10-17, 64 and 128 px, 0-2 % noise) -1.1 to +1.4.

A still Bayer snapshot read as one colour image keeps every pixel's own colour at its reading
(GAP's exact projection), noise included. Each of the mosaic's four 2 x 2 phases is one colour
seen on a quarter-resolution grid, a grey still reading of its own: its noise is estimated and
it is denoised as a monochrome still reading is (coded_exposure_still.still_noise_sigma and
denoise_reading). The noise is read from the four phases at once (the sensor's noise is one
level; a phase alone has a quarter of the pixels to read it from): they are laid side by side,
apart by a column and a row of unseen pixels, so that no neighbourhood mixes two colours.
"""

from __future__ import annotations

import numpy as np

from engine.systems import coded_exposure_still as mono
from engine.systems.coded_exposure_still import denoise_reading, still_noise_sigma, still_test

PHASES = ((0, 0), (0, 1), (1, 0), (1, 1))


def _side_by_side(planes: list[np.ndarray], fill) -> np.ndarray:
    """Four (h, w) planes as one (2h + 1, 2w + 1) image, `fill` between them."""
    h, w = planes[0].shape
    out = np.full((2 * h + 1, 2 * w + 1), fill, dtype=planes[0].dtype)
    for (i, j), plane in zip(PHASES, planes, strict=True):
        out[i * (h + 1) : i * (h + 1) + h, j * (w + 1) : j * (w + 1) + w] = plane
    return out


def _phases(a: np.ndarray) -> list[np.ndarray]:
    h, w = (a.shape[0] // 2) * 2, (a.shape[1] // 2) * 2
    return [a[i:h:2, j:w:2] for i, j in PHASES]


def mosaic_still_test(
    y: np.ndarray, mask: np.ndarray, terms: np.ndarray
) -> tuple[bool, dict, dict]:
    """still_test for a snapshot y (1, H, W) of a Bayer mosaic: each 2 x 2 phase tested alone,
    their z-scores pooled per kind (sum / 2); the parts are those of the whole mosaic."""
    parts, why = mono.reading_parts(y, mask, terms)
    if not parts:
        return False, {"used": False, "reason": f"not tested: {why}"}, {}
    phases = []
    for i, j in PHASES:
        _, phase, _ = still_test(y[:, i::2, j::2], mask[:, i::2, j::2], terms[:, i::2, j::2])
        if "motion_z" not in phase:
            return False, {"used": False, "reason": "not tested: " + phase["reason"]}, parts
        phases.append(phase["motion_z"])
    pooled = {kind: sum(z[kind] for z in phases) / 2.0 for kind in phases[0]}
    by_phase = {f"{i}{j}": z for (i, j), z in zip(PHASES, phases, strict=True)}
    whose = "each 2 x 2 phase's reading (z pooled over the four)"
    return mono.motion_verdict(pooled, parts, whose, {"motion_z_by_phase": by_phase})


def mosaic_noise_sigma(
    reading: np.ndarray, code_sum: np.ndarray, valid: np.ndarray
) -> tuple[float, dict]:
    """The noise of a still mosaic's reading (H, W), from its four phases side by side."""
    return still_noise_sigma(
        _side_by_side(_phases(reading), 0.0),
        _side_by_side(_phases(code_sum), 0.0),
        _side_by_side(_phases(valid), False),
    )


def denoise_mosaic_reading(
    reading: np.ndarray, code_sum: np.ndarray, valid: np.ndarray, sigma: float
) -> tuple[np.ndarray, dict]:
    """Each phase of the reading denoised on its own (denoise_reading: SURE picks the denoiser
    per phase, the reading as it is among them); an odd last row or column stays as read."""
    out = np.array(reading, copy=True)
    h, w = (reading.shape[0] // 2) * 2, (reading.shape[1] // 2) * 2
    reports = {}
    for (i, j), plane, sums, seen in zip(
        PHASES, _phases(reading), _phases(code_sum), _phases(valid), strict=True
    ):
        if not seen.any():
            reports[f"{i}{j}"] = {"used": False, "reason": "no pixel of this phase is seen"}
            continue
        denoised, reports[f"{i}{j}"] = denoise_reading(plane, sums, seen, sigma)
        out[i:h:2, j:w:2] = np.where(seen, denoised, plane)
    used = [name for name, r in reports.items() if r.get("used")]
    reason = (
        f"each 2 x 2 phase of the mosaic denoised on its own by SURE at noise {sigma:.4g}: "
        f"{len(used)} of 4 phases denoised (the others kept as read, SURE's choice)"
    )
    return out.astype(reading.dtype), {"used": bool(used), "reason": reason, "phases": reports}
