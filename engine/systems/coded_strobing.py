"""coded_strobing: a periodic scene through a per-slot binary shutter -> its slot-rate series.

Known period: the harmonic model (engine.periodic) fitted to every pixel at once by least
squares, then only the harmonics whose energy over all pixels stands out of the noise are kept
(the support is shared: location-enforced sparsity) and the fit is redone on them.
Unknown period: every candidate fundamental in the range is scored by the residual of the
harmonic model over all pixels (coarse grid, then the best dips refined). Half a fundamental
contains all its harmonics and so fits at least as well; of the candidates that explain the
data within the noise, the highest fundamental is taken.
"""

from __future__ import annotations

import math
import time

import numpy as np

from api_schemas import JobSpec
from engine import periodic
from engine.solvers.driver import ProgressCallback, Trace
from engine.systems.common import SystemOutcome, data_scale

GRID_DENSITY = 4  # coarse points per residual dip of the highest harmonic
REFINE_DIPS, REFINE_POINTS, REFINE_PASSES = 8, 21, 3
MAX_CANDIDATES = 200_000
KEEP_SIGMAS = 5.0  # a harmonic is kept when its energy is this far above the noise's
SIGMAS_OF_TOLERANCE = 3.0


def _harmonics(model, f0: float, frames: int) -> tuple[int, list[str]]:
    nyquist = 1.0 / (2.0 * model.slot_seconds)
    q = max(1, math.floor(nyquist / f0 * (1 - 1e-9)))
    notes = []
    if model.max_harmonic is not None:
        q = min(q, model.max_harmonic)
    # at most half as many unknowns per pixel as frames, so the residual still measures the
    # noise that the harmonic selection compares against
    cap = max(1, (frames // 2 - 1) // 2)
    if q > cap:
        notes.append(
            f"{q} harmonics fit under the slots' Nyquist rate but only {frames} frames were "
            f"seen; {cap} kept (set max_harmonic, or capture more frames)."
        )
        q = cap
    return q, notes


def _search(model, code, y_basis, frames: int, total: float, trace: Trace) -> dict:
    low_p, high_p = model.period_range_seconds
    f_lo, f_hi = 1.0 / high_p, 1.0 / low_p
    q, _ = _harmonics(model, f_hi, frames)  # one model size for every candidate: fair scores
    step = 1.0 / (GRID_DENSITY * total * q)
    count = int((f_hi - f_lo) / step) + 1
    if count > MAX_CANDIDATES:
        count, step = MAX_CANDIDATES, (f_hi - f_lo) / (MAX_CANDIDATES - 1)
    grid = np.linspace(f_lo, f_hi, count)
    args = (code, y_basis, q, model.slots_per_frame, model.slot_seconds)
    t0 = time.perf_counter()
    scores = periodic.residuals(grid, *args)
    # refine the best dips (local minima of the coarse curve) by ever finer grids
    interior = np.r_[True, scores[1:] <= scores[:-1]] & np.r_[scores[:-1] <= scores[1:], True]
    dips = np.flatnonzero(interior)
    dips = dips[np.argsort(scores[dips])[:REFINE_DIPS]]
    refined = []
    for i in dips:
        centre, width = grid[i], step
        for _ in range(REFINE_PASSES):
            local = np.clip(centre + np.linspace(-width, width, REFINE_POINTS), f_lo, f_hi)
            local_scores = periodic.residuals(local, *args)
            best = int(np.argmin(local_scores))
            centre, width = local[best], 2 * width / (REFINE_POINTS - 1)
        refined.append((float(centre), float(local_scores[best])))
    trace.solve_s += time.perf_counter() - t0
    best_score = min(s for _, s in refined)
    energy = float(np.sum(np.asarray(y_basis) ** 2))
    n_obs = frames * y_basis.shape[1]
    n_res = max(n_obs - (2 * q + 1) * y_basis.shape[1], 1)
    sigma2 = best_score / n_res
    tolerance = SIGMAS_OF_TOLERANCE * sigma2 * math.sqrt(2 * n_res) + 1e-9 * energy
    fits = [(f, s) for f, s in refined if s <= best_score + tolerance]
    f0 = max(f for f, _ in fits)
    best_f = min(refined, key=lambda fs: fs[1])[0]
    # the curve in the report: at most 256 points, each the lowest score of its bin
    bins = np.array_split(np.arange(count), min(256, count))
    curve = [
        [float(1 / grid[b[np.argmin(scores[b])]]), float(scores[b].min() / energy)] for b in bins
    ]
    return {
        "f0": f0,
        "search_harmonics": q,
        "candidates": count,
        "score_curve": curve,
        "refined_dips": [[1 / f, s / energy] for f, s in sorted(refined)],
        "noise_variance_estimate": sigma2,
        "choice_reason": (
            f"{len(fits)} of {len(refined)} refined dips explain the data within the noise "
            f"(residual within {SIGMAS_OF_TOLERANCE:g} sigma of the best); the highest "
            "fundamental among them is taken, since half a fundamental fits at least as well"
            + ("" if f0 == best_f else f" (the lowest residual was at period {1 / best_f:.6g} s)")
        ),
    }


def _select_harmonics(f0, code, y, q, model, frames):
    """Keep the harmonics whose energy over all pixels stands out of the noise; refit."""
    coef, cols, a = periodic.fit(f0, code, y, q, model.slots_per_frame, model.slot_seconds)
    residual = float(np.sum((a @ coef - y) ** 2))
    pixels = y.shape[1]
    dof = max(frames - a.shape[1], 1) * pixels
    sigma2 = residual / dof
    variance = sigma2 * np.diag(np.linalg.pinv(np.asarray(a.T @ a, np.float64)))
    power = np.sum(np.asarray(coef, np.float64) ** 2, axis=1)
    # Under noise alone a harmonic's energy over P pixels is a chi-square with 2P degrees of
    # freedom: mean `null`, relative spread 1/sqrt(P); keep it when KEEP_SIGMAS spreads above.
    factor = 1.0 + KEEP_SIGMAS / np.sqrt(pixels)
    keep = [0]
    for h in range(1, q + 1):
        idx = [h, q + h]
        null = pixels * float(np.sum(variance[idx]))
        if float(np.sum(power[idx])) > factor * null + 1e-12 * float(np.sum(power)):
            keep.append(h)
    coef, cols, a = periodic.fit(
        f0, code, y, q, model.slots_per_frame, model.slot_seconds, keep=np.asarray(keep)
    )
    return coef, cols, a, keep, sigma2, factor


def solve(
    spec: JobSpec,
    arrays: dict[str, np.ndarray],
    dtype: np.dtype,
    progress: ProgressCallback | None = None,
) -> SystemOutcome:
    model = spec.model
    meas = arrays["measurements"].astype(np.float64)
    code_np = arrays["code"].astype(np.float64)
    frames, L = meas.shape[0], model.slots_per_frame
    pixel_shape = meas.shape[1:]
    slots = frames * L
    total = slots * model.slot_seconds
    open_per_frame = code_np.reshape(frames, L).sum(axis=1)
    level = meas / np.maximum(open_per_frame, 1).reshape(-1, *([1] * len(pixel_shape)))
    observed = np.broadcast_to(
        (open_per_frame > 0).reshape(level.shape[:1] + (1,) * len(pixel_shape)), level.shape
    )
    scale, scale_reason = data_scale(spec.recon.data_scale, level, observed)
    # The fit and the result are in the requested precision; the period search scores each
    # candidate as ||Y||^2 - ||Q^T Y||^2, differences of nearly equal energies, so it is float64
    # numpy whatever the precision (engine.periodic.residuals), and so are the phases.
    y_np = meas.reshape(frames, -1) / scale
    y = np.asarray(y_np, dtype)
    code = np.asarray(code_np, dtype)

    trace = Trace(solver="harmonic_least_squares")
    search = {}
    if model.period_seconds is None:
        u, s, _ = np.linalg.svd(y_np, full_matrices=False)
        search = _search(model, code_np, u * s, frames, total, trace)
        f0 = search["f0"]
    else:
        f0 = 1.0 / model.period_seconds
    if progress is not None:
        progress(0.8)

    q, notes = _harmonics(model, f0, frames)
    t0 = time.perf_counter()
    coef, cols, a, keep, sigma2, factor = _select_harmonics(f0, code, y, q, model, frames)
    d = periodic.dictionary(f0, q, slots, model.slot_seconds, dtype)
    series = np.asarray(d[:, cols] @ coef)  # (N, P)
    period_slots = max(2, round(1.0 / (f0 * model.slot_seconds)))
    one_period = np.asarray(
        periodic.dictionary(f0, q, period_slots, model.slot_seconds, dtype)[:, cols] @ coef
    )
    trace.solve_s += time.perf_counter() - t0
    trace.iterations = 1 + (search.get("candidates", 0))
    trace.stop_reason = (
        f"period searched over {search['candidates']} candidates, then least squares"
        if search
        else "least squares at the given period"
    )
    y_norm = float(np.linalg.norm(y))
    residual = float(np.linalg.norm(a @ coef - y)) / (y_norm if y_norm > 0 else 1.0)
    if progress is not None:
        progress(1.0)

    report_model = {
        "system": "coded_strobing",
        "period_seconds": 1.0 / f0,
        "fundamental_hz": f0,
        "period_source": "searched" if search else "given",
        "harmonics_modelled": q,
        "harmonics_kept": keep,
        "harmonic_count": len(keep) - 1,
        "keep_rule": (
            f"harmonic energy over all pixels > {factor:.3g} x the noise's (a {KEEP_SIGMAS:g}-"
            "sigma excess for a chi-square over the pixels)"
        ),
        "noise_sigma_estimate": float(np.sqrt(sigma2) * scale),
        "slots": slots,
        "capture_seconds": total,
        "one_period_slots": period_slots,
        "data_scale": scale,
        "data_scale_reason": scale_reason,
    }
    if search:
        report_model["search"] = {k: v for k, v in search.items() if k != "f0"}
    x = (series * scale).reshape(slots, *pixel_shape).astype(dtype)
    period = (one_period * scale).reshape(period_slots, *pixel_shape).astype(dtype)
    return SystemOutcome(
        x=x,
        trace=trace,
        residual=residual,
        model=report_model,
        warnings=notes,
        extras={"one_period": period},
    )
