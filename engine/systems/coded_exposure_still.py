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
being the naive baseline.

Other labs' masks (zoo seed 11's members): a calibrated mask (transmissions up to 2) has
continuous code sums, standardised in quantile classes (code_sum_classes), and read its three
still members still and its pans and objects moving; a pattern translated a row a sub-frame
(CACTI) and an 8 x 8 tile are the same code again when shifted by their period, so such shifts
are no null (null_timings); a 2 x 2 tile leaves too few distinct shifts and is not tested
(those shifts had read every member of it still, z up to 1e14 from a null of three values).

The reading of a still scene is then denoised (denoise_reading): weighted TV or a quadratic
smoothness penalty, whichever SURE prefers, or none, at the noise level recon.noise_sigma gives
as a number, else at the reading's own estimate (still_noise_sigma: the code sums scatter the
noise's strength over the frame independently of the scene; "estimate" reads textures as noise
and is not used here). On the 18 noisy still members of those seeds the own estimate came
within 0.83-1.19 of the noise added on 16; on two photographs its slope stood under
NOISE_SLOPE_Z standard errors and no noise was read (with their estimates SURE had kept their
readings anyway); 0 on the six noise-free ones (a white texture of 128 x 128 read 0.085 of
its range before the slope had to stand out, 0 on 12 codes since). The given level instead of
the estimate: -1.97 to +2.45 dB; the reading denoised at the given level against the
noise-aware reconstruction it replaces: +2.1 to +16.9 dB on shapes and photographs, -0.3 to
-3.0 on the five smooth fields, where the non-local prior is the better smoother.

A colour sensor (model.bayer; engine.systems.coded_exposure_colour) takes the same test on the
mosaic's reading; a still scene there is one colour image whose mask is the code sum (GAP with
the colour TV: each pixel's own colour is its reading, the prior gives the other two), not
denoised further (bayer takes no noise level). Colour seeds 10-13 (64 x 64, RGGB, 0 and 1 %
noise): the eight still captures read still, +1.3 to +7.3 dB over reading them as a video; the
eight pans at 1 px moving (detail z +4.0 to +51).

On those 72 members, without a level, the gain over the held reading, min / median: -10.03 /
+3.81 dB before, +0.71 / +6.91 with the test (still members -10.03 / +3.67 -> +6.78 / +11.98,
all 24 read still; crossing objects -0.39 / +3.19 -> +1.20 / +3.19; pans the same but one slow
noisy pan read still, +2.25 -> +3.58): python -m bench coded_exposure_still.
"""

from __future__ import annotations

import functools
import hashlib

import jax
import jax.numpy as jnp
import numpy as np
from scipy.ndimage import convolve, gaussian_filter, uniform_filter

from engine.auto.sure import reading_risk, sure_risk
from engine.harmonic_fill import harmonic_fill
from engine.priors.smoothness import gradient_energy_gradient
from engine.priors.total_variation import TotalVariation

MOTION_Z = 3.0
BLOCK = 8  # px: a block's motion is one velocity (c times the gradient on two axes)
NULL_SHIFTS = 128
SMOOTH_PX = 1.0  # the gradient's Gaussian, so that the reading's speckle does not make it
SHIFT_SEED = 0
# A shift whose timing correlates with the code's own beyond this is the same code, not a null
# (a random mask's shifts correlate within +-0.1 at 48 x 48); shifts are drawn up to
# NULL_ATTEMPTS x NULL_SHIFTS times, and with fewer than half of NULL_SHIFTS kept there is no
# test
MAX_NULL_CORRELATION, NULL_ATTEMPTS = 0.3, 4
CODE_SUM_CLASSES = 16
# The still reading's own noise estimate (still_noise_sigma): its gradient's smoothing, and the
# fewest pixels a code-sum class needs to enter
SIGMA_SMOOTH_PX, MIN_CLASS_PIXELS = 1.5, 10
# and how many standard errors (of the class means' own sampling) the slope must stand out by
NOISE_SLOPE_Z = 2.0
# With a noise level, the still reading's denoisers, among which SURE picks (and the reading
# itself): TV at these multiples of the noise sigma times the rms code sum (the weight that is
# that many sigmas of the reading's noise where every pixel opens as often), and a quadratic
# smoothness penalty at these multiples of the mean squared code sum (a blur of about
# sqrt(2 x factor) px where every pixel opens as often), which smooth fields want: TV alone
# left the smooth still members of four zoo seeds (23, 2027, 100, 11) 2.2-3.3 dB below the
# noise-aware reconstruction, which shapes and photographs it beat by up to 17 dB; with these
# (SURE picked 0.1 or 0.3; 0.5-32, tried first, all lost to the reading) 0.3-3.0 below
TV_FACTORS = (0.25, 0.5, 1.0, 2.0, 4.0)
SMOOTH_FACTORS = (0.03, 0.1, 0.3, 1.0)
FISTA_ITERATIONS, TV_INNER = 100, 10
SURE_WINDOW = 128  # px a side: a larger frame's denoiser is chosen on its central window


@functools.partial(jax.jit, static_argnames=("penalty", "iterations"))
def weighted_denoise(
    reading: jax.Array,
    precision: jax.Array,
    weight: jax.Array,
    penalty: str,
    iterations: int = FISTA_ITERATIONS,
) -> jax.Array:
    """argmin_s 0.5 sum_p precision_p (s_p - reading_p)^2 + weight TV(s) (penalty "tv") or
    + 0.5 weight ||D s||^2 ("smooth"), by FISTA; its step 1 / the smooth part's exact
    Lipschitz bound (the data term is diagonal, ||D^T D|| <= 8). With the code sum squared as
    precision the data term is 0.5 ||code_sum s - y||^2: each pixel weighed by how often it
    opened, its reading's noise being the snapshot's over the code sum."""
    top = jnp.max(precision) + (8.0 * weight if penalty == "smooth" else 0.0)
    step = 1.0 / jnp.maximum(top, jnp.finfo(reading.dtype).tiny)
    prior = TotalVariation(weight, ndim=2, iterations=TV_INNER)

    def body(_, state):
        x, z, t = state
        gradient = precision * (z - reading)
        if penalty == "smooth":
            moved = z - step * (gradient + weight * gradient_energy_gradient(z))
        else:
            moved = prior.prox(z - step * gradient, step)
        t_next = (1.0 + jnp.sqrt(1.0 + 4.0 * t * t)) / 2.0
        return moved, moved + ((t - 1.0) / t_next) * (moved - x), t_next

    one = jnp.asarray(1.0, reading.dtype)
    return jax.lax.fori_loop(0, iterations, body, (reading, reading, one))[0]


def denoise_reading(
    still: np.ndarray, code_sum: np.ndarray, valid: np.ndarray, sigma: float
) -> tuple[np.ndarray, dict]:
    """The still reading (H, W) denoised by whichever of TV_FACTORS' and SMOOTH_FACTORS'
    penalties has the lowest SURE (engine.auto.sure; the reading's noise sigma / code sum on
    each valid pixel), or kept where none is below the reading's; sigma is the snapshot's noise
    on the same scale. On a frame larger than SURE_WINDOW a side the risks are those of its
    central window (two solves a candidate there; the chosen one then runs on the whole
    frame). Returns the image and the report."""
    dtype = still.dtype
    squared = np.where(valid, code_sum, 0.0) ** 2
    per_pixel = np.where(valid, sigma / np.maximum(code_sum, 1e-30), 0.0)
    candidates = {
        f"tv x{f:g}": ("tv", f * sigma * float(np.sqrt(squared[valid].mean()))) for f in TV_FACTORS
    }
    candidates |= {f"smooth x{f:g}": ("smooth", f * float(squared[valid].mean()))
                   for f in SMOOTH_FACTORS}  # fmt: skip

    def denoiser(penalty: str, weight: float, precision: jax.Array):
        strength = jnp.asarray(weight, dtype)
        return lambda a: weighted_denoise(jnp.asarray(a, dtype), precision, strength, penalty)

    window = tuple(
        slice(max((n - SURE_WINDOW) // 2, 0), max((n - SURE_WINDOW) // 2, 0) + SURE_WINDOW)
        for n in still.shape
    )
    part = np.asarray(still[window], np.float64)
    precision = jnp.asarray(squared[window], dtype)
    risks = {"reading": reading_risk(valid[window], per_pixel[window])}
    for name, (penalty, weight) in candidates.items():
        risks[name], _ = sure_risk(
            denoiser(penalty, weight, precision), part, valid[window], per_pixel[window]
        )
    best = min(risks, key=risks.get)
    report = {
        "sure_by_denoiser": risks,
        "denoiser": best,
        "sure_window": [int(n) for n in part.shape],
    }
    if best == "reading":
        reason = "SURE: every denoiser tried has a higher risk than the reading as it is"
        return still, {**report, "used": False, "reason": reason}
    denoised = denoiser(*candidates[best], jnp.asarray(squared, dtype))(still)
    reason = (
        f"SURE: {best} (TV: times sigma and the rms code sum; smooth: times the mean squared "
        "code sum), each pixel weighed by its code sum squared, has the lowest estimated "
        "risk, below the reading's"
    )
    return np.asarray(denoised).astype(dtype), {**report, "used": True, "reason": reason}


def code_sum_classes(code_sum: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(H, W) int: pixels that open alike. A 0/1 mask's code sums are a few integers, each a
    class; a calibrated mask's are all different, and then CODE_SUM_CLASSES quantile bins
    are (one pixel a class would leave no spread to standardise)."""
    values = np.unique(code_sum[valid])
    if len(values) <= CODE_SUM_CLASSES:
        return np.searchsorted(values, code_sum)
    edges = np.quantile(code_sum[valid], np.linspace(0, 1, CODE_SUM_CLASSES + 1)[1:-1])
    return np.searchsorted(edges, code_sum)


def standardised_centroid(mask: np.ndarray, code_sum: np.ndarray, valid: np.ndarray):
    """(H, W): each pixel's time centroid of its open sub-frames (weighted by the mask's
    transmissions), centred and scaled to unit spread among the valid pixels of its code-sum
    class (code_sum_classes); 0 elsewhere."""
    frames = mask.shape[0]
    t = np.arange(frames, dtype=np.float64)[:, None, None] - (frames - 1) / 2
    c = np.where(valid, (mask * t).sum(0) / np.where(valid, code_sum, 1), 0.0)
    classes = code_sum_classes(code_sum, valid)
    for k in np.unique(classes[valid]):
        same = valid & (classes == k)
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


def motion_scores(
    reading: np.ndarray, mask: np.ndarray, valid: np.ndarray
) -> dict[str, float] | None:
    """How far the reading's detail ("detail": c times its gradient) and its level ("level":
    c) follow its own code's timing beyond a shifted code's, in the shifts' standard
    deviations (module docstring); None where too few shifts give a code of another timing
    (null_timings)."""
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

    null = np.asarray(
        [shares(np.roll(c, offset, axis=(0, 1))) for offset in null_timings(c, valid)]
    )
    if len(null) < NULL_SHIFTS // 2:
        return None
    true = np.asarray(shares(c))
    z = (true - null.mean(axis=0)) / np.maximum(null.std(axis=0), 1e-30)
    return {"detail": float(z[0]), "level": float(z[1])}


def null_timings(c: np.ndarray, valid: np.ndarray) -> list[tuple[int, int]]:
    """Up to NULL_SHIFTS circular shifts (dy, dx) of the timing c that give another code (a
    correlation with c over the valid pixels of at most MAX_NULL_CORRELATION, and not one
    already drawn): a mask that repeats itself (a tile, or one pattern translated from
    sub-frame to sub-frame) shifted by its period is the same code, and such shifts would read
    a moving scene as still; a tile of a few pixels has too few distinct shifts for a null at
    all. Offsets, not arrays: a large frame's shifted copies would not all fit in memory."""
    h, w = c.shape
    rng = np.random.default_rng(SHIFT_SEED)
    centred = np.where(valid, c - c[valid].mean(), 0.0)
    norm = float(np.sqrt(np.sum(centred**2)))
    if norm == 0:
        return []
    kept: list[tuple[int, int]] = []
    seen = {hashlib.sha1(c.tobytes()).digest()}
    for _ in range(NULL_ATTEMPTS * NULL_SHIFTS):
        offset = (
            int(rng.integers(BLOCK // 2, h - BLOCK // 2)),
            int(rng.integers(BLOCK // 2, w - BLOCK // 2)),
        )
        moved = np.roll(c, offset, axis=(0, 1))
        key = hashlib.sha1(moved.tobytes()).digest()
        if key in seen:  # a tiled mask's shifts by its period give the same code again
            continue
        seen.add(key)
        centred_moved = np.where(valid, moved - moved[valid].mean(), 0.0)
        denominator = norm * max(float(np.sqrt(np.sum(centred_moved**2))), 1e-30)
        if abs(float(np.sum(centred * centred_moved))) / denominator <= MAX_NULL_CORRELATION:
            kept.append(offset)
            if len(kept) == NULL_SHIFTS:
                break
    return kept


def still_noise_sigma(
    reading: np.ndarray, code_sum: np.ndarray, valid: np.ndarray
) -> tuple[float, dict]:
    """The noise of a still snapshot, from its reading alone: a pixel's reading carries the
    snapshot's noise over its code sum, and the code sums are scattered over the frame
    independently of the scene, so the mean squared high-pass of the reading (a pixel less the
    mean of its valid 3 x 3 neighbourhood), class by class of code sum, grows with the noise
    variance that high-pass carries there (v sigma^2, v from the code sums) on top of the
    scene's own, which is the same in every class: the slope of those means against v is
    sigma^2. Only the flatter half of the frame (its smoothed gradient at most the median)
    enters: edges add a texture too uneven between classes. Returns (sigma, report)."""
    weight = valid.astype(np.float64)
    box = np.ones((3, 3))
    count = convolve(weight, box, mode="nearest")
    mean = convolve(reading * weight, box, mode="nearest") / np.maximum(count, 1)
    high_pass = reading - mean
    inverse = np.where(valid, 1.0 / np.where(valid, code_sum, 1) ** 2, 0.0)
    n = np.maximum(count, 1)
    factor = (1 - 1 / n) ** 2 * inverse + (convolve(inverse, box, mode="nearest") - inverse) / n**2
    gy, gx = np.gradient(gaussian_filter(np.where(valid, reading, mean), SIGMA_SMOOTH_PX))
    steep = np.hypot(gy, gx)
    used = valid & (count >= 6)
    if not used.any():
        return 0.0, {"sigma": 0.0, "reason": "no pixel with a valid neighbourhood"}
    used &= steep <= np.median(steep[used])
    classes = code_sum_classes(code_sum, valid)
    x, y, w, spread = [], [], [], []
    for k in np.unique(classes[used]):
        same = used & (classes == k)
        if same.sum() >= MIN_CLASS_PIXELS:
            x.append(factor[same].mean())
            y.append(np.mean(high_pass[same] ** 2))
            spread.append(np.var(high_pass[same] ** 2))
            w.append(same.sum())
    x, y, w, spread = (np.asarray(a, np.float64) for a in (x, y, w, spread))
    if len(x) < 3 or np.ptp(x) == 0:
        return 0.0, {"sigma": 0.0, "reason": "too few code-sum classes to read the noise from"}
    dx = x - np.average(x, weights=w)
    leverage = float(np.sum(w * dx * dx))
    slope = float(np.sum(w * dx * (y - np.average(y, weights=w))) / leverage)
    # each class mean's own sampling error, not the fit's: a strong texture's energy makes
    # the means wander, and the slope with them
    error = float(np.sqrt(np.sum(w * dx * dx * spread))) / leverage
    report = {"slope_z": slope / max(error, 1e-300), "slope_z_needed": NOISE_SLOPE_Z}
    if slope < NOISE_SLOPE_Z * error:
        reason = (
            f"no noise read from the still reading: its high-pass energy rises with the noise it "
            f"would carry by {report['slope_z']:.2f} standard errors, under {NOISE_SLOPE_Z:g}"
        )
        return 0.0, {"sigma": 0.0, **report, "reason": reason}
    sigma = float(np.sqrt(slope))
    reason = (
        f"estimated from the still reading: its high-pass energy against the noise it carries, "
        f"over {len(x)} code-sum classes of its flatter half ({report['slope_z']:.1f} standard "
        "errors)"
    )
    return sigma, {"sigma": sigma, **report, "reason": reason}


def reading_parts(y: np.ndarray, mask: np.ndarray, terms: np.ndarray) -> tuple[dict, str]:
    """One snapshot y (1, H, W) under mask (T, H, W) read as still (terms: each measurement's
    data term, engine.measurement_validity): the reading (H, W), its valid and clipped pixels
    and the code sum; empty, with why, where the snapshot is too small to take still_test."""
    h, w = mask.shape[1:]
    if min(h, w) < 2 * BLOCK:
        return {}, f"a frame under {2 * BLOCK} px a side has too few blocks"
    code_sum = mask.sum(axis=0)
    observed = code_sum > 0
    valid = observed & (terms[0] == 1)
    if valid.sum() < BLOCK * BLOCK:
        return {}, "too few observed linear pixels"
    reading = np.where(observed, y[0] / np.where(observed, code_sum, 1), 0.0)
    parts = {
        "reading": reading,
        "valid": valid,
        "clipped": observed & (terms[0] == -1),
        "code_sum": code_sum,
    }
    return parts, ""


def still_test(y: np.ndarray, mask: np.ndarray, terms: np.ndarray) -> tuple[bool, dict, dict]:
    """Whether one snapshot y (1, H, W) under mask (T, H, W) shows no motion (terms: each
    measurement's data term, engine.measurement_validity): (still, report, parts), parts
    those of reading_parts."""
    parts, why = reading_parts(y, mask, terms)
    if not parts:
        return False, {"used": False, "reason": f"not tested: {why}"}, {}
    reading, valid = parts["reading"], parts["valid"]
    scores = motion_scores(np.where(valid, reading, 0.0), mask, valid)
    if scores is None:
        why = "the code's timing repeats itself too closely for a shifted code to differ from it"
        return False, {"used": False, "reason": f"not tested: {why}"}, parts
    return motion_verdict(scores, parts)


def motion_verdict(
    scores: dict[str, float], parts: dict, whose: str = "the reading", report: dict | None = None
) -> tuple[bool, dict, dict]:
    """still_test's answer from its motion z-scores (`whose` reading they are): still where
    every one is under MOTION_Z; `report` adds fields of the caller's."""
    report = {"motion_z": scores, "motion_z_threshold": MOTION_Z, **(report or {})}
    shown = ", ".join(f"{name} {z:+.2f}" for name, z in scores.items())
    if max(scores.values()) >= MOTION_Z:
        reason = (
            f"{whose} follows the code's timing beyond shifted codes' ({shown} standard "
            f"deviations; {MOTION_Z:g} or more is motion): the scene moved; the "
            "reconstruction is kept"
        )
        return False, {**report, "used": False, "reason": reason}, parts
    reason = (
        f"{whose} follows the code's timing no further than shifted codes' do ({shown} "
        f"standard deviations, under {MOTION_Z:g}): read as a still scene"
    )
    return True, {**report, "used": True, "reason": reason}, parts


def hold_still(
    y: np.ndarray,
    mask: np.ndarray,
    terms: np.ndarray,
    dtype,
    sigma: float | None = None,
    tested: tuple[bool, dict, dict] | None = None,
) -> tuple[np.ndarray | None, dict]:
    """y (1, H, W) on the internal scale, terms (1, H, W) each measurement's data term
    (engine.measurement_validity: 1 linear, -1 clipped, 0 left out), sigma the snapshot's noise
    on that scale if given (else the reading's own estimate, still_noise_sigma): where the
    snapshot shows no motion (still_test, or its answer `tested`), the still reading (T, H, W)
    denoised by SURE at a positive noise level (denoise_reading); else None. And the report."""
    still, report, parts = tested if tested is not None else still_test(y, mask, terms)
    if not still:
        return None, report
    reading, valid, clipped = parts["reading"], parts["valid"], parts["clipped"]
    code_sum = parts["code_sum"]
    # a pixel with no linear measurement: the harmonic fill of the reading around it (at least
    # its reading where it is clipped: a clipped reading is a floor on the scene there)
    fill = harmonic_fill(np.where(valid, reading, 0.0), valid)
    image = np.where(valid, reading, np.where(clipped, np.maximum(fill, reading), fill))
    reason = report["reason"] + (
        ", every sub-frame the snapshot divided by its code sum; where a pixel has no linear "
        "measurement, the harmonic fill of the reading around it (at least the reading where "
        "it is clipped); no reconstruction is run"
    )
    image = image.astype(dtype)
    if sigma is None:
        sigma, report["noise_sigma_estimate"] = still_noise_sigma(reading, code_sum, valid)
    if sigma:
        image, report["denoise"] = denoise_reading(image, code_sum, valid, sigma)
        image = np.where(clipped, np.maximum(image, reading), image).astype(dtype)
        if report["denoise"]["used"]:
            reason += "; then " + report["denoise"]["reason"]
    out = np.broadcast_to(image, mask.shape).copy()
    return out, {**report, "reason": reason}
