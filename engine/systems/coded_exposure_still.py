"""coded_exposure, one snapshot: is the scene still? If so, the snapshot divided by the code sum
is the scene, exactly.

One coded snapshot of a still scene is y = s * sum_t m_t, so its reading y / sum_t m_t is s
itself; every prior-driven reconstruction of one snapshot instead spreads part of a still
texture into changes in time (GAP with the non-local prior 4-10 dB below that reading on the
natural still members of zoo seeds 23 and 2027). The capture says whether the scene moved:
where it did, a pixel's reading is s - (v . grad s) c to first order, c the time centroid of
that pixel's open sub-frames (sum_t t m_t / sum_t m_t, centred), so the reading's fine detail
follows c times the image's gradient. Where it did not, the reading does not depend on the
code at all.

motion_scores measures that, twice: in each BLOCK x BLOCK block, the share of the reading's
high-pass explained by c * d/dy and c * d/dx of the (smoothed) reading ("detail": a texture
moving) and by c alone ("level": a pixel's brightness changing during the exposure, as where
an object's edge sweeps past), averaged over blocks, each against the same with c moved by
random circular shifts (a code that belongs to another place, as a still scene's reading is to
its own); z = (true - shifts' mean) / their spread. c is standardised within each code sum
first: the reading's noise (y's noise / sum_t m_t) and |c| both grow as fewer sub-frames open,
which read noisy still scenes as moving (z +2 to +5) before.

On zoo seeds 23, 2027, 100 and 11 (72 members, 24 still; 48 x 48, T = 8) with NULL_SHIFTS
shifts the still members read "detail" z -2.2 to +2.7 and "level" z up to +1.0; a scene moved
where either reaches MOTION_Z (3, the usual three standard deviations; not fitted: 32 shifts
left still members at up to 2.5). "detail" alone read 5 of the 24 crossing objects still
(+1.7 to +2.8), two at a cost of 3.3 dB, whose "level" z was +6.6 and +9.4; with both, two of
them (+2.7 and +0.9 "level"), where the reading was 0.2 dB below the reconstruction and 1.4 dB
above it. Where the scene is read still, the reading replaces the reconstruction on every
linear, observed pixel, and the reconstruction's mean in time fills the rest: a moving scene
read still costs what the reconstruction gained over that reading, never more, the reading
being the naive baseline. Not tested with recon.noise_sigma given (the noise-aware
reconstruction denoises a still scene; the reading, not yet). On those 72 members the gain over
the held reading, min / median: -10.03 / +3.81 dB before, +0.71 / +5.10 with the test (still
members -10.03 / +3.67 -> +2.54 / +7.89, all 24 read still; crossing objects -0.39 / +3.19 ->
+0.98 / +3.19; pans the same but one slow noisy pan read still, +2.25 -> +3.58):
python -m bench coded_exposure_still.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter, uniform_filter

MOTION_Z = 3.0
BLOCK = 8  # px: a block's motion is one velocity (c times the gradient on two axes)
NULL_SHIFTS = 128
SMOOTH_PX = 1.0  # the gradient's Gaussian, so that the reading's speckle does not make it
SHIFT_SEED = 0


def standardised_centroid(mask: np.ndarray, code_sum: np.ndarray, valid: np.ndarray):
    """(H, W): each pixel's time centroid of its open sub-frames, centred and scaled to unit
    spread among the valid pixels with the same code sum; 0 elsewhere."""
    frames = mask.shape[0]
    t = np.arange(frames, dtype=np.float64)[:, None, None] - (frames - 1) / 2
    c = np.where(valid, (mask * t).sum(0) / np.maximum(code_sum, 1), 0.0)
    for k in np.unique(code_sum[valid]):
        same = valid & (code_sum == k)
        spread = c[same].std()
        c[same] = (c[same] - c[same].mean()) / spread if spread > 0 else 0.0
    return c


def _blocks(a: np.ndarray) -> np.ndarray:
    rows, cols = a.shape[0] // BLOCK, a.shape[1] // BLOCK
    cut = a[: rows * BLOCK, : cols * BLOCK].reshape(rows, BLOCK, cols, BLOCK)
    flat = cut.transpose(0, 2, 1, 3).reshape(rows * cols, BLOCK * BLOCK)
    return flat - flat.mean(axis=1, keepdims=True)


def explained_share(high_pass: np.ndarray, features: list[np.ndarray]) -> float:
    """Mean over blocks of the share of the high-pass that the features explain (least squares
    in each block, every array's block mean removed)."""
    target = _blocks(high_pass)
    stacked = np.stack([_blocks(f) for f in features], axis=2)
    gram = np.einsum("npi,npj->nij", stacked, stacked) + 1e-12 * np.eye(len(features))
    rhs = np.einsum("npi,np->ni", stacked, target)
    coef = np.linalg.solve(gram, rhs[..., None])[..., 0]
    energy = np.maximum(np.einsum("np,np->n", target, target), 1e-30)
    return float(np.mean(np.einsum("ni,ni->n", coef, rhs) / energy))


def motion_scores(reading: np.ndarray, mask: np.ndarray, valid: np.ndarray) -> dict[str, float]:
    """How far the reading's detail ("detail": c times its gradient) and its level ("level":
    c) follow its own code's timing beyond a shifted code's, in the shifts' standard
    deviations (module docstring)."""
    code_sum = mask.sum(axis=0)
    c = standardised_centroid(mask, code_sum, valid)
    weight = valid.astype(np.float64)
    count = uniform_filter(weight, 3)
    filled = uniform_filter(reading * weight, 3) / np.maximum(count, 1e-12)
    r = np.where(valid, reading, filled)
    gy, gx = np.gradient(gaussian_filter(r, SMOOTH_PX))
    high_pass = r - uniform_filter(r, 3)

    def shares(timing: np.ndarray) -> tuple[float, float]:
        return (
            explained_share(high_pass, [timing * gy, timing * gx]),
            explained_share(high_pass, [timing]),
        )

    h, w = r.shape
    rng = np.random.default_rng(SHIFT_SEED)
    shifted = []
    for _ in range(NULL_SHIFTS):
        offset = (
            int(rng.integers(BLOCK // 2, h - BLOCK // 2)),
            int(rng.integers(BLOCK // 2, w - BLOCK // 2)),
        )
        shifted.append(shares(np.roll(c, offset, axis=(0, 1))))
    null = np.asarray(shifted)
    true = np.asarray(shares(c))
    z = (true - null.mean(axis=0)) / np.maximum(null.std(axis=0), 1e-30)
    return {"detail": float(z[0]), "level": float(z[1])}


def hold_still(
    y: np.ndarray, mask: np.ndarray, terms: np.ndarray, x: np.ndarray
) -> tuple[np.ndarray, dict]:
    """y (1, H, W) and x (T, H, W) on one scale, terms (1, H, W) each measurement's data term
    (engine.measurement_validity: 1 linear, -1 clipped, 0 left out): x, or the still reading
    where the snapshot shows no motion; and the report."""
    h, w = mask.shape[1:]
    if min(h, w) < 2 * BLOCK:
        return x, {
            "used": False,
            "reason": f"not tested: a frame under {2 * BLOCK} px a side has too few blocks",
        }
    code_sum = mask.sum(axis=0)
    observed = code_sum > 0
    valid = observed & (terms[0] == 1)
    if valid.sum() < BLOCK * BLOCK:
        return x, {"used": False, "reason": "not tested: too few observed linear pixels"}
    reading = np.where(observed, y[0] / np.where(observed, code_sum, 1), 0.0)
    scores = motion_scores(np.where(valid, reading, 0.0), mask, valid)
    report = {"motion_z": scores, "motion_z_threshold": MOTION_Z}
    shown = ", ".join(f"{name} {z:+.2f}" for name, z in scores.items())
    if max(scores.values()) >= MOTION_Z:
        reason = (
            f"the reading follows the code's timing beyond shifted codes' ({shown} standard "
            f"deviations; {MOTION_Z:g} or more is motion): the scene moved; the "
            "reconstruction is kept"
        )
        return x, {**report, "used": False, "reason": reason}
    mean = x.mean(axis=0)
    # a clipped reading is a floor on the scene there, as the reconstruction's bound is
    clipped = observed & (terms[0] == -1)
    still = np.where(valid, reading, np.where(clipped, np.maximum(mean, reading), mean))
    reason = (
        f"the reading follows the code's timing no further than shifted codes' do ({shown} "
        f"standard deviations, under {MOTION_Z:g}): read as a still scene, every sub-frame is "
        "the snapshot divided by its code sum; where a pixel has no linear measurement, the "
        "reconstruction's mean in time (at least the reading where it is clipped)"
    )
    out = np.broadcast_to(still.astype(x.dtype), x.shape).copy()
    return out, {**report, "used": True, "reason": reason}
