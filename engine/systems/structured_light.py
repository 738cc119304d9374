"""structured_light: coded stripe images of a participating medium -> its density volume.

Every camera ray is one small problem b = A_a rho (m equations, D unknowns) with the same A
for all rays (stripes) or for all rays of a camera row (per-row patterns), so each method does
its m x D and D x D algebra once (per row) and treats all T*H*W rays as one batch
(engine.solvers.per_ray). Methods: ls (minimum-norm least squares), nnls, and the
three L1 programs of Gu et al. (cs_value, cs_gradient, cs_both) by ADMM with the data as an
exact constraint, or, given recon.weight or recon.noise_sigma, as a penalty. cs_3d is 3-D TV:
cs_gradient with the L1 of the differences between neighbouring rays as well
(engine.solvers.volume_admm), one problem over the volume, started from per-ray cs_gradient,
whose gradients set the weight between the two directions. (With cs_both's value term as well
it was worse: median NRMSE 1.00 x per-ray cs_gradient's over 40 zoo members against 0.93.)
With stripes every ray has the same null space, and the coupling cannot tell one ray's unseen
part from its neighbour's: cs_3d gains little over per-ray methods on smooth media. With
per-row patterns neighbouring rows see the medium through different codes, and the coupling
pools them (bench.structured_light_zoo measures both).
`auto` holds out a quarter of the patterns at a time and keeps the method that predicts them
best, on the brightest block of rays.

Attenuation (Gu et al., section 5): solve without it, compute from that density how much light
each voxel receives and returns (engine.operators.structured_light), re-solve with those
factors, and repeat; sigma_t null is the value whose corrected density best explains the data
through the attenuation it implies itself (consistency_residual).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import jax.numpy as jnp
import numpy as np

from api_schemas import JobSpec
from engine.operators.differences import difference_norm_sq
from engine.operators.structured_light import Sided, attenuation_factors, pattern_sides
from engine.solvers import per_ray
from engine.solvers.common import relative_misfit
from engine.solvers.driver import ProgressCallback, Trace
from engine.solvers.volume_admm import VolumeWeights, volume_admm
from engine.systems.common import SystemOutcome, data_scale

METHODS = ("ls", "nnls", "cs_value", "cs_gradient", "cs_both", "cs_3d")
CS_WEIGHTS = {"cs_value": (1.0, 0.0), "cs_gradient": (0.0, 1.0), "cs_both": (1.0, 1.0)}
ADMM_ITERATIONS, ADMM_TOL = 300, 1e-5
VOLUME_ITERATIONS = 400  # cs_3d's relative change and residual settle by 200-400 (48^3 .. 128^3)
# cs_3d's weight across rays: this share of the ratio of the per-ray solution's mean absolute
# differences along rays to those across rays (the Laplace-prior rule, weight ~ 1 / scale, is
# ACROSS_SHARE = 1). Fitted on 12 smoke volumes (48^3; small, large and mixed puffs, two seeds,
# compressions 1/4 and 1/8), where the best fixed weight was 0.25-0.5 and the rule gave 0.7-1.3;
# checked on the structured-light zoo (bench.structured_light_zoo), other seeds.
ACROSS_SHARE = 0.5
# With per-row codes the held-out patterns see what the coupling adds (neighbouring rows'
# codes differ), and the share is chosen among these by their prediction on the brightest
# block: on the zoo (24 x 24 rays, D = 32, seed 1, five kinds, m = 8, shares 0.5 .. 4) the
# held-out minimum was the NRMSE minimum on every member (0.5 on none); with stripes it was on
# 2 of 10 and lost up to 0.08 NRMSE against the fixed share, which stripes keep. The held-out
# fits stop at SHARE_ITERATIONS (a ranking, not a result: at 128^3 the search took as long as
# the solve at the full count).
ROW_CODE_SHARES = (1.0, 2.0, 4.0)
SHARE_ITERATIONS = 150
# per-row codes with too few patterns to hold a quarter out: among 2, 4 and 8, 4 was below 2
# on 17 of 20 zoo members at m = 4 (24 x 24 x 32, seeds 0-3, five kinds; median NRMSE 0.43 ->
# 0.40; 8 was lower still on sheets and the sphere, higher on small puffs); checked on seeds
# 10-11 (16 x 16 x 32): below 2 on 9 of 10, median 0.57 -> 0.52
ROW_CODE_FEW = 4.0
CS_3D_START = "cs_gradient"  # cs_3d's per-ray start: its own objective without the coupling
# the start runs this many ADMM steps, not ADMM_ITERATIONS: it sets the across weight and where
# the volume's ADMM begins, and 100 steps gave the same cs_3d NRMSE as 300 (within 0.005 on 20
# zoo members under per-row codes, 24 x 24 x 32, m = 4 and 8; the 128^3 smoke 0.0154 both) at
# 32 s instead of 40 s a 128^3 volume with 32 per-row patterns
PILOT_ITERATIONS = 100
ACROSS_MAX = 4.0  # rays that barely differ: tie them, but not past 4x the along-ray weight
NNLS_ITERATIONS = 500
FOLDS, CV_RAYS = 4, 1024
# penalty weight per unit of noise sigma (internal scale): the best weights of a sweep on the
# simulated medium (scenes.structured_light, 32x16x16, 16 patterns) were 0.1 at 1% noise
# (sigma 0.17) and 0.3 at 3% (sigma 0.5)
NOISE_WEIGHT = 0.6
SIGMA_OPTICAL_DEPTHS = np.geomspace(
    0.05, 5.0, 7
)  # the largest optical depth each tried value gives
# sigma_t is scored on SIGMA_LINES whole lines of rays, each value after SIGMA_PASSES passes:
# on the two-sided captures of bench.structured_light.sigma_rows (seeds 0 and 1, optical depths
# 0.1-2, noise-free) 4 passes lost 1.5-3.5x NRMSE at depths 1-2 against the true sigma_t, 6 and
# 8 were within 10 % everywhere; checked on seeds 2 and 3 (sigma_t within 9 %). The lines hold
# at least SIGMA_RAYS rays: with 4 lines of 16 rays, 1 % noise read seeds 2-3 up to 60 % off;
# with all 16 lines sigma_t was within 10 % on every capture of seeds 0-3 at 0, 1 and 3 % noise
# (bench.structured_light, `sigma`), within 2.3 % noise-free (9 % before)
SIGMA_LINES, SIGMA_PASSES, SIGMA_RAYS = 4, 6, 256
# golden-section steps after the coarse grid: the bracket around the best value spans two
# neighbours 2.15x apart (a log-width of 1.53), and 8 steps narrow it to 0.618^8 of that (0.03,
# a few per cent)
SIGMA_REFINE = 8
SIGMA_FLAT = 1.05  # residuals within 5% of the best: sigma_t is not pinned down
# passes stop once the density changes by less than 1%: past that a pass moves the error by
# the per-pass solve's own inexactness (measured on the simulated medium: +-15% of an error
# already 20x below the uncorrected one), not by the correction
ATTENUATION_TOL = 1e-2


@dataclass(frozen=True)
class Settings:
    method: str
    weights: per_ray.CsWeights | VolumeWeights | None  # None for ls / nnls
    max_iter: int
    tol: float | None
    dtype: np.dtype
    grid: tuple[int, int] | None = None  # cs_3d: the H x W grid the rays lie on


def to_rays(volume: np.ndarray) -> np.ndarray:
    """(T, D, H, W) -> (T, H*W, D)."""
    t, d, h, w = volume.shape
    return volume.transpose(0, 2, 3, 1).reshape(t, h * w, d)


def to_volume(rays, shape) -> np.ndarray:
    """(T, H*W, D) -> (T, D, H, W)."""
    t, d, h, w = shape
    return np.asarray(rays).reshape(t, h, w, d).transpose(0, 3, 1, 2)


def solve_rays(
    settings: Settings, patterns, b, attenuation=None, x0=None, progress=None, budget_s=None
):
    """One reconstruction of every ray: b (T, R, m) -> x (T, R, D), and its trace; budget_s
    (None: none) the wall-clock seconds the iterative methods may take."""
    dtype = settings.dtype
    depth = patterns.shape[1]
    if settings.method == "ls":
        t0 = time.perf_counter()
        x = per_ray.min_norm_least_squares(patterns, attenuation, b)
        trace = Trace(solver="min_norm_least_squares", iterations=1, stop_reason="closed form")
        trace.solve_s = time.perf_counter() - t0
        return x, trace
    if settings.method == "nnls":
        xs = per_ray.patterns_only(patterns, attenuation, dtype)
        return per_ray.nnls_rays(
            xs, b, settings.max_iter, settings.tol, x0, progress, time_budget_s=budget_s
        )
    weights = settings.weights
    if settings.method == "cs_3d":
        return volume_admm(
            patterns,
            attenuation,
            b,
            settings.grid,
            weights,
            settings.max_iter,
            settings.tol,
            x0=x0,
            time_budget_s=budget_s,
            progress=progress,
        )
    frames = b.shape[0]
    tau = difference_norm_sq(frames, "valid") if weights.time > 0 else 0.0
    metric = (1.0 + tau) * np.eye(depth) + per_ray.depth_gram(depth)
    fuse = attenuation is None and weights.data is None
    xs = per_ray.make_x_step(patterns, metric, attenuation, dtype, fused_b=b if fuse else None)
    return per_ray.cs_admm(
        xs,
        b,
        weights,
        settings.max_iter,
        settings.tol,
        x0=x0,
        time_budget_s=budget_s,
        progress=progress,
    )


def _folds(m: int, rng) -> list[np.ndarray]:
    return np.array_split(rng.permutation(m), FOLDS)


def held_out_error(settings, patterns, b) -> float:
    """Relative error predicting each quarter of the patterns from the other three quarters."""
    m = patterns.shape[0]
    errors, norms = 0.0, 0.0
    for held in _folds(m, np.random.default_rng(0)):
        keep = np.setdiff1d(np.arange(m), held)
        x, _ = solve_rays(settings, patterns[keep], b[..., keep])
        seen = per_ray.patterns_only(patterns[held], None, settings.dtype)
        predicted = np.asarray(per_ray.forward(seen, x))
        truth = np.asarray(b[..., held])
        errors += float(np.sum((predicted - truth) ** 2))
        norms += float(np.sum(truth**2))
    return float(np.sqrt(errors / max(norms, 1e-300)))


def consistency_residual(settings, patterns, b, factors_of=None, passes: int = 0) -> float:
    """How far the density found with attenuation factors_of(x) (None: none) after `passes`
    correction passes is from explaining b through the factors it implies itself:
    ||A diag(factors_of(x)) x - b|| / ||b||."""
    x, _ = solve_rays(settings, patterns, b)
    factors = None
    if factors_of is not None:
        for _ in range(passes):
            x, _ = solve_rays(settings, patterns, b, factors_of(x), x0=x)
        factors = factors_of(x)
    seen = per_ray.patterns_only(patterns, factors, settings.dtype)
    return float(relative_misfit(per_ray.forward(seen, x), b))


def code_rows(patterns: np.ndarray, rows) -> np.ndarray:
    """The patterns of the camera rows `rows` (indices or a slice): per-row patterns (m, D, H)
    restricted to them; stripes (m, D) as they are."""
    return patterns[..., rows] if patterns.ndim == 3 else patterns


def brightest_block(
    b: np.ndarray, grid: tuple[int, int], rays: int
) -> tuple[np.ndarray, tuple, slice]:
    """The indices (row-major) of the block of at most `rays` neighbouring rays, as square as
    the grid allows, that holds the most light, the block's (rows, cols) and its grid rows."""
    h, w = grid
    rows = min(h, max(1, int(np.sqrt(rays))))
    cols = min(w, max(1, rays // rows))
    energy = np.sum(np.asarray(b, np.float64) ** 2, axis=(0, 2)).reshape(h, w)
    window = np.lib.stride_tricks.sliding_window_view(energy, (rows, cols)).sum(axis=(-2, -1))
    top, left = np.unravel_index(int(np.argmax(window)), window.shape)
    index = np.arange(h * w).reshape(h, w)[top : top + rows, left : left + cols]
    return index.ravel(), (rows, cols), slice(int(top), int(top) + rows)


def across_weight(x, grid: tuple[int, int], share: float = ACROSS_SHARE) -> tuple[float, str]:
    """cs_3d's weight across rays from a per-ray solution x (T, R, D): `share` x the ratio of
    its mean |difference| along rays to that across, at most ACROSS_MAX x share / ACROSS_SHARE."""
    frames, _, depth = np.shape(x)
    v = np.asarray(x, np.float64).reshape(frames, *grid, depth)
    along = float(np.mean(np.abs(np.diff(v, axis=-1))))
    across = [float(np.mean(np.abs(np.diff(v, axis=a)))) for a in (1, 2) if v.shape[a] > 1]
    if not across:
        return 0.0, "one ray: nothing to couple"
    level = float(np.mean(across))
    cap = ACROSS_MAX * share / ACROSS_SHARE
    weight = cap if level <= 0 else min(cap, share * along / level)
    return weight, (
        f"{share:g} x the per-ray solution's mean |difference| along rays ({along:.3g}) "
        f"over that across rays ({level:.3g}), at most {cap:g}"
    )


def pilot_settings(settings_of, frames: int = 1) -> Settings:
    """cs_3d's per-ray start: CS_3D_START for at most PILOT_ITERATIONS steps."""
    settings = settings_of(CS_3D_START, frames)
    return replace(settings, max_iter=min(settings.max_iter, PILOT_ITERATIONS))


def across_share(settings_of, patterns, b, grid, pilot, deadline=None) -> tuple[float, str, dict]:
    """The share of across_weight's ratio for cs_3d: ACROSS_SHARE for stripes; for per-row
    codes, the one of ROW_CODE_SHARES whose cs_3d best predicts held-out patterns on the
    brightest block of the grid of rays (`pilot` their per-ray solution). Past `deadline` (a
    perf_counter time) no further share is tried (none: the fixed share)."""
    if patterns.ndim == 2:
        return ACROSS_SHARE, f"stripes: the fixed share {ACROSS_SHARE:g}", {}
    m = patterns.shape[0]
    fixed = f"the fixed share {ROW_CODE_FEW:g}"
    if m < FOLDS * 2:
        return (
            ROW_CODE_FEW,
            f"per-row codes, only {m} patterns (too few to hold a quarter out): {fixed}",
            {},
        )
    rays, block, block_rows = brightest_block(np.asarray(b), grid, CV_RAYS)
    codes, sample, start = code_rows(patterns, block_rows), b[:, rays], pilot[:, rays]
    scores = {}
    for share in ROW_CODE_SHARES:
        if deadline is not None and time.perf_counter() > deadline:
            break
        weight, _ = across_weight(start, block, share)
        settings = settings_of("cs_3d", grid=block, across=weight)
        settings = replace(settings, max_iter=min(settings.max_iter, SHARE_ITERATIONS))
        scores[share] = held_out_error(settings, codes, sample)
    if not scores:
        return (
            ROW_CODE_FEW,
            f"per-row codes, recon.time_budget_s spent before the search: {fixed}",
            {},
        )
    best = min(scores, key=scores.get)
    cut = "" if len(scores) == len(ROW_CODE_SHARES) else ", cut short by recon.time_budget_s"
    why = (
        f"per-row codes: the share whose cs_3d best predicts held-out patterns ({FOLDS}-fold, "
        f"the brightest {block[0]} x {block[1]} block of rays{cut})"
    )
    return best, why, {f"{k:g}": v for k, v in scores.items()}


def choose_method(settings_of, patterns, b, grid) -> tuple[str, str, dict[str, float]]:
    m = patterns.shape[0]
    if m < FOLDS * 2:
        # on the structured-light zoo at m = 2 and 4 (compressions 1/16 and 1/8), cs_3d's
        # median NRMSE was below per-ray cs_both's on every kind of medium
        return (
            "cs_3d",
            f"only {m} patterns: too few to hold a quarter out, so the method that uses the most "
            "prior knowledge (cs_3d: the differences along and across rays)",
            {},
        )
    rays, block, block_rows = brightest_block(np.asarray(b), grid, CV_RAYS)
    sample, codes = b[:, rays], code_rows(patterns, block_rows)
    pilot, _ = solve_rays(pilot_settings(settings_of), codes, sample)
    share, _, _ = across_share(settings_of, codes, sample, block, pilot)  # the block: whole
    across, _ = across_weight(pilot, block, share)
    scores = {
        name: held_out_error(settings_of(name, grid=block, across=across), codes, sample)
        for name in METHODS
    }
    best = min(scores, key=scores.get)
    return (
        best,
        f"predicts held-out patterns best: relative error {scores[best]:.3g} "
        f"({FOLDS}-fold over patterns, the brightest {block[0]} x {block[1]} block of rays)",
        scores,
    )


def _settings_factory(spec: JobSpec, dtype, penalty_weight: float | None):
    recon = spec.recon
    temporal = spec.model.temporal == "smooth"

    def settings_of(method: str, frames: int = 1, grid=None, across: float = 0.0) -> Settings:
        time_weight = spec.model.temporal_weight if (temporal and frames > 1) else 0.0
        if method == "cs_3d":
            weights = VolumeWeights(0.0, 1.0, across, time_weight, penalty_weight)
            return Settings(
                method,
                weights,
                recon.max_iter or VOLUME_ITERATIONS,
                recon.tol or ADMM_TOL,
                dtype,
                grid,
            )
        if method in CS_WEIGHTS:
            value, gradient = CS_WEIGHTS[method]
            weights = per_ray.CsWeights(value, gradient, time_weight, penalty_weight)
            return Settings(
                method, weights, recon.max_iter or ADMM_ITERATIONS, recon.tol or ADMM_TOL, dtype
            )
        return Settings(method, None, recon.max_iter or NNLS_ITERATIONS, recon.tol, dtype)

    return settings_of


def _penalty_weight(spec: JobSpec, patterns: np.ndarray, scale: float):
    recon = spec.recon
    if recon.weight is not None:
        return recon.weight, "given by recon.weight: data as a penalty"
    if recon.noise_sigma:
        weight = NOISE_WEIGHT * recon.noise_sigma / scale
        return weight, f"{NOISE_WEIGHT:g} x noise_sigma (internal scale): data as a penalty"
    return None, "none: the data are an exact constraint (noise-free model)"


def attenuation_of(sigma_int: float, projector_from, shape, m: int):
    """x (T, R, D) -> the factors its density puts on every voxel: (T, R, D) when every pattern
    comes from one side, Sided (one set of factors per side) when they do not."""
    sides, index = pattern_sides(projector_from, m)
    one_hot = np.zeros((len(sides), m))
    one_hot[index, np.arange(m)] = 1.0

    def factors_of(x_rays):
        volume = jnp.asarray(to_volume(x_rays, shape))
        per_side = [
            jnp.asarray(to_rays(np.asarray(attenuation_factors(volume, sigma_int, side))))
            for side in sides
        ]
        if len(sides) == 1:
            return per_side[0].astype(x_rays.dtype)
        factors = jnp.stack(per_side, axis=-2).astype(x_rays.dtype)  # (T, R, G, D)
        return Sided(factors, jnp.asarray(one_hot, x_rays.dtype))

    return factors_of


def lowest_transmission(factors) -> float:
    values = factors.factors if isinstance(factors, Sided) else factors
    return float(jnp.min(values))


def estimate_sigma(settings, patterns, b, shape, attenuation_spec, x0):
    """sigma_t (internal units): the value whose corrected density, after SIGMA_PASSES passes,
    best explains the data through the attenuation it implies (consistency_residual), on
    SIGMA_LINES whole lines along the projector's path (attenuation couples their rays). First
    among values giving the reconstruction a largest optical depth of 0.05 .. 5 (and 0), then
    refined by golden-section search in log sigma between the best one's neighbours (the
    lines: SIGMA_LINES, or more to score at least SIGMA_RAYS rays). Only a
    capture with patterns from two opposite sides pins it down (the schema refuses the
    estimate otherwise): from one side a denser medium explains the data as well, and from two
    only the right sigma_t lets one non-negative density meet both sides' patterns exactly.
    (Before, each value was scored by how well it predicted held-out patterns: 2-43 % off the
    true sigma_t and up to 2.1x its NRMSE on the noise-free bench captures; now within 1 %
    and 10 %, at a third of the time, since no folds are fitted.)"""
    _, depth, h, w = shape
    m = patterns.shape[0]
    sides, _ = pattern_sides(attenuation_spec.projector_from, m)
    grid = np.arange(h * w).reshape(h, w)
    if sides[0] in ("left", "right"):  # light runs along rows
        count = min(h, max(SIGMA_LINES, -(-SIGMA_RAYS // w)))
        lines = np.unique(np.linspace(0, h - 1, count).round().astype(int))
        rays, sub_shape = grid[lines].ravel(), (1, depth, len(lines), w)
    else:
        count = min(w, max(SIGMA_LINES, -(-SIGMA_RAYS // h)))
        lines = np.unique(np.linspace(0, w - 1, count).round().astype(int))
        rays, sub_shape = grid[:, lines].ravel(), (1, depth, h, len(lines))
    sub_b = b[:1, rays]
    if patterns.ndim == 3:  # per-row codes: the schema admits them with light along rows only
        patterns = code_rows(patterns, lines)
    sub_x = jnp.asarray(to_volume(x0[:1, rays], sub_shape))
    depth_max = max(
        float(jnp.max(-jnp.log(jnp.maximum(attenuation_factors(sub_x, 1.0, side), 1e-30))))
        for side in sides
    )
    scores: dict[float, float] = {}

    def score(sigma: float) -> float:
        if sigma not in scores:
            factors_of = None
            if sigma > 0:
                factors_of = attenuation_of(sigma, attenuation_spec.projector_from, sub_shape, m)
            scores[sigma] = consistency_residual(
                settings, patterns, sub_b, factors_of, SIGMA_PASSES
            )
        return scores[sigma]

    coarse = [0.0] + [float(od / depth_max) for od in SIGMA_OPTICAL_DEPTHS if depth_max > 0]
    for sigma in coarse:
        score(sigma)
    best = min(scores, key=scores.get)
    if best > 0 and len(sides) > 1:
        i = coarse.index(best)
        ratio = coarse[2] / coarse[1]
        low = np.log(coarse[i - 1] if i > 1 else best / ratio)
        high = np.log(coarse[i + 1] if i + 1 < len(coarse) else best * ratio)
        golden = (np.sqrt(5.0) - 1.0) / 2.0
        c, d = high - golden * (high - low), low + golden * (high - low)
        for _ in range(SIGMA_REFINE):
            if score(float(np.exp(c))) < score(float(np.exp(d))):
                high, d = d, c
                c = high - golden * (high - low)
            else:
                low, c = c, d
                d = low + golden * (high - low)
        best = min(scores, key=scores.get)
    return best, dict(sorted(scores.items()))


def _nrmse(x, truth: np.ndarray) -> float:
    return float(np.linalg.norm(np.asarray(x, np.float64) - truth) / np.linalg.norm(truth))


def solve(
    spec: JobSpec,
    arrays: dict[str, np.ndarray],
    dtype: np.dtype,
    progress: ProgressCallback | None = None,
) -> SystemOutcome:
    model = spec.model
    meas = np.asarray(arrays["measurements"], np.float64)
    single = meas.ndim == 3
    if single:
        meas = meas[None]
    frames, m, h, w = meas.shape
    patterns = np.asarray(arrays["patterns"], np.float64)
    depth = patterns.shape[1]
    shape = (frames, depth, h, w)

    # the density a ray would have if it were uniform: b_k / (light pattern k puts on the ray)
    light = patterns.sum(axis=1)  # (m,), or (m, H) per row
    if light.ndim == 2:
        light = light.T[:, None, :]
    level = np.abs(meas).transpose(0, 2, 3, 1) / np.where(light > 0, light, np.inf)
    scale, scale_reason = data_scale(
        spec.recon.data_scale, level.max(axis=-1), np.ones(level.shape[:-1], bool)
    )
    b = jnp.asarray(meas.transpose(0, 2, 3, 1).reshape(frames, h * w, m) / scale, dtype)
    penalty, penalty_reason = _penalty_weight(spec, patterns, scale)
    settings_of = _settings_factory(spec, dtype, penalty)

    t0 = time.perf_counter()
    budget = spec.recon.time_budget_s

    def remaining(share: float = 1.0) -> float | None:
        """What is left of recon.time_budget_s (None: no budget); a solve always runs at least
        its first chunk of iterations."""
        if budget is None:
            return None
        return max(share * (budget - (time.perf_counter() - t0)), 1e-3)

    report: dict = {"system": "structured_light", "patterns": m, "depth": depth}
    if model.method == "auto":
        method, method_reason, scores = choose_method(settings_of, patterns, b, (h, w))
        report["method_scores"] = scores
    else:
        method, method_reason = model.method, "given"
    # progress (and with it a cancel check) over cs_3d's per-ray start, the solve and every
    # attenuation pass
    stages = (
        1
        + (method == "cs_3d")
        + (model.attenuation.iterations if model.attenuation is not None else 0)
    )

    def stage_progress(stage: int):
        if progress is None:
            return None
        return lambda fraction: progress((stage + fraction) / stages)

    pilot, pilot_trace, first_stage = None, None, 0
    if method == "cs_3d":
        pilot, pilot_trace = solve_rays(
            pilot_settings(settings_of, frames),
            patterns,
            b,
            progress=stage_progress(0),
            budget_s=remaining(0.5),  # the start gets half of what is left, the volume the rest
        )
        left = remaining()
        share, share_reason, share_scores = across_share(
            settings_of,
            patterns,
            b,
            (h, w),
            pilot,
            None if left is None else time.perf_counter() + 0.25 * left,
        )
        across, across_reason = across_weight(pilot, (h, w), share)
        report.update(
            across_weight=across,
            across_weight_reason=across_reason,
            across_share=share,
            across_share_reason=share_reason,
            across_share_scores=share_scores,
        )
        settings = settings_of(method, frames, (h, w), across)
        first_stage = 1
    else:
        settings = settings_of(method, frames)
    coupled = settings.weights is not None and settings.weights.time > 0
    report.update(
        method=method,
        method_reason=method_reason,
        compression=m / depth,
        data_term=penalty_reason,
        penalty_weight=penalty,
        temporal=(
            "smooth (L1 of each voxel's change between time steps, weight "
            f"{model.temporal_weight:g})"
            if coupled
            else "independent"
        ),
    )
    x, trace = solve_rays(
        settings,
        patterns,
        b,
        x0=pilot,
        progress=stage_progress(first_stage),
        budget_s=remaining(),
    )
    if pilot_trace is not None:
        pilot_trace.absorb(trace)
        pilot_trace.stop_reason, pilot_trace.notes = trace.stop_reason, trace.notes
        trace = pilot_trace
    truth = None  # with a ground truth, the attenuation passes report their error as well
    if "ground_truth" in arrays and model.attenuation is not None:
        gt = np.asarray(arrays["ground_truth"], np.float64)
        truth = to_rays(gt[None] if single else gt) / scale
    trace.solver = f"structured_light_{method}:{trace.solver}"
    warnings: list[str] = []
    final_factors = None  # the attenuation the final density implies (None: no attenuation)
    if model.attenuation is not None:
        att = model.attenuation
        if att.sigma_t is None:
            # on whole lines of rays, not a grid: cs_3d's per-ray start stands in for it there
            line_method = CS_3D_START if method == "cs_3d" else method
            sigma_int, scores = estimate_sigma(settings_of(line_method), patterns, b, shape, att, x)
            sigma_reason = "estimated: the most self-consistent (relative residual through the "
            "attenuation the corrected density implies) among " + ", ".join(
                f"{s / scale:.3g}: {e:.4g}" for s, e in scores.items()
            )
            close = [s / scale for s, e in scores.items() if e <= SIGMA_FLAT * scores[sigma_int]]
            if max(close) > 2 * max(min(close), 1e-300) or min(close) == 0 < max(close):
                warnings.append(
                    f"sigma_t is poorly determined by these data: residuals within 5% of "
                    f"the best for sigma_t from {min(close):.3g} to {max(close):.3g}; give "
                    "sigma_t if it is known (a calibration of the medium)."
                )
        else:
            sigma_int, sigma_reason = att.sigma_t * scale, "given"
        factors_of = attenuation_of(sigma_int, att.projector_from, shape, m)
        history, history_start = [], x
        for i in range(att.iterations):
            if budget is not None and time.perf_counter() - t0 >= budget:
                warnings.append(
                    f"recon.time_budget_s ({budget:g} s) was spent after {i} of "
                    f"{att.iterations} attenuation passes; the density is that of pass {i}."
                )
                break
            a = factors_of(x)
            x_new, tr = solve_rays(
                settings,
                patterns,
                b,
                a,
                x0=x,
                progress=stage_progress(first_stage + i + 1),
                budget_s=remaining(),
            )
            trace.absorb(tr)
            change = float(jnp.linalg.norm(x_new - x) / jnp.maximum(jnp.linalg.norm(x_new), 1e-30))
            x = x_new
            consistent = per_ray.forward(per_ray.patterns_only(patterns, factors_of(x), dtype), x)
            entry = {
                "iteration": i + 1,
                "relative_change": change,
                "residual": float(relative_misfit(consistent, b)),
            }
            if truth is not None:
                entry["nrmse"] = _nrmse(x, truth)
            history.append(entry)
            if change < ATTENUATION_TOL:
                break
        final_factors = factors_of(x)
        if truth is not None:
            history.insert(0, {"iteration": 0, "nrmse": _nrmse(history_start, truth)})
        report["attenuation"] = {
            "sigma_t": sigma_int / scale,
            "sigma_t_reason": sigma_reason,
            "projector_from": att.projector_from,
            "iterations": history,
            "lowest_transmission": lowest_transmission(final_factors),
        }
    solve_s = time.perf_counter() - t0
    trace.solve_s = max(trace.solve_s, solve_s - trace.compile_s)
    xs = per_ray.patterns_only(patterns, final_factors, dtype)
    residual = float(relative_misfit(per_ray.forward(xs, x), b))
    report.update(data_scale=scale, data_scale_reason=scale_reason)
    volume = to_volume(x, shape) * scale
    if single:
        volume = volume[0]
    return SystemOutcome(
        x=volume.astype(dtype), trace=trace, residual=residual, model=report, warnings=warnings
    )
