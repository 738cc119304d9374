"""Compressive structured light: the seed's tables, our speed against scipy's per-ray solvers,
the attenuation passes and the temporal coupling.

    .venv/bin/python -m bench structured_light [--quick]

1. 1-D: 32 smoke rays (scenes.structured_light.smoke_ray), D = 128, m = 32 random binary
   patterns (p = 0.5), noise-free: median and worst NRMSE per method beside the seed's.
2. 128^3 volume (scenes.structured_light.smoke_volume), m = 8 .. 128 (compression 1/16 .. 1):
   NRMSE for all five methods, table and plot.
3. Speed at 128^3, m = 32: cs_both in a fresh process (engine time and peak resident memory),
   beside scipy.optimize.nnls and a HiGHS linear program (scipy.optimize.linprog) per ray on
   the same data, with their NRMSE.
4. Attenuation (sigma_t 0.05 per unit density per voxel on the 128^3 volume): NRMSE per pass.
5. Temporal coupling: a 64^3 medium over 8 steps drifting 0.25 or 1 voxel per step, m = 16,
   smooth against independent, per ray and cs_3d.
6. sigma_t from a two-sided capture (bench.structured_light.sigma_rows): the estimate's error
   and the corrected NRMSE at largest optical depths 0.1 .. 2.
Writes bench/results/structured_light*.{md,csv} and structured_light.png.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np

from bench.reference_cs_lp import cs_both_lp
from bench.report import plot_error_against, write_table

METHODS = ("ls", "nnls", "cs_value", "cs_gradient", "cs_both", "cs_3d")
SEED_1D = {"ls": 0.330, "nnls": 0.177, "cs_value": 0.026, "cs_gradient": 0.007, "cs_both": 0.001}


def _job(capture: dict, recon: dict | None = None, **model) -> object:
    import engine

    spec = {"model": {"system": "structured_light", **model}, "recon": recon or {}}
    return engine.reconstruct(spec, capture)


def _ray_errors(x: np.ndarray, truth: np.ndarray) -> np.ndarray:
    x, truth = x.reshape(len(x), -1), truth.reshape(len(truth), -1)
    return np.linalg.norm(x - truth, axis=0) / np.linalg.norm(truth, axis=0)


def one_dimensional(rays: int) -> list[dict]:
    from scenes import simulate_smoke_rays

    capture = simulate_smoke_rays(depth=128, patterns=32, rays=rays)
    rows = []
    for method in METHODS:
        errors = _ray_errors(_job(capture, method=method).array, capture["ground_truth"])
        rows.append(
            {
                "method": method,
                "median_nrmse": float(np.median(errors)),
                "worst_nrmse": float(errors.max()),
                "seed_nrmse": SEED_1D[method],
            }
        )
        print(rows[-1], flush=True)
    return rows


def volume_table(size: int, patterns: tuple[int, ...]) -> list[dict]:
    from scenes import simulate_structured_light

    rows = []
    for m in patterns:
        capture = simulate_structured_light(depth=size, height=size, width=size, patterns=m)
        for method in METHODS:
            result = _job(capture, method=method)
            rows.append(
                {
                    "method": method,
                    "m": m,
                    "compression": m / size,
                    "nrmse": result.report.metrics.nrmse,
                    "seconds": result.report.timings_s["engine"],
                }
            )
            print(rows[-1], flush=True)
    return rows


def ours_in_fresh_process(size: int, m: int) -> dict:
    """cs_both on the speed case in its own process, so the peak memory is this job's."""
    code = (
        "import json, resource, sys, time\n"
        "from bench.structured_light import _job\n"
        "from scenes import simulate_structured_light\n"
        f"capture = simulate_structured_light(depth={size}, height={size}, width={size}, "
        f"patterns={m})\n"
        "t0 = time.perf_counter()\n"
        "result = _job(capture, method='cs_both')\n"
        "wall = time.perf_counter() - t0\n"
        "t = result.report.timings_s\n"
        "print(json.dumps({'engine_s': t['engine'] - t['metrics'], 'compile_s': t['compile'], "
        "'wall_s': wall, 'nrmse': result.report.metrics.nrmse, "
        "'iterations': result.report.solver.iterations, "
        "'peak_mb': resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def nnls_rows(size: int, m: int, iterations: tuple[int, ...]) -> list[dict]:
    """Our NNLS at a few iteration counts, for time against error beside scipy's."""
    from scenes import simulate_structured_light

    capture = simulate_structured_light(depth=size, height=size, width=size, patterns=m)
    rows = []
    for count in iterations:
        import engine

        result = engine.reconstruct(
            {
                "model": {"system": "structured_light", "method": "nnls"},
                "recon": {"max_iter": count},
            },
            capture,
        )
        t = result.report.timings_s
        rows.append(
            {
                "solver": f"ours (engine, nnls, batched FISTA, {count} iterations)",
                "method": "nnls",
                "rays_solved": size * size,
                "seconds": t["engine"] - t["metrics"],
                "nrmse": result.report.metrics.nrmse,
            }
        )
        print(rows[-1], flush=True)
    return rows


def baselines(size: int, m: int, lp_rays: int | None) -> list[dict]:
    """scipy per ray on the same capture; lp_rays: solve only that many rays (evenly spaced)
    and scale the time to all of them (quick runs)."""
    from scipy.optimize import nnls

    from scenes import simulate_structured_light

    capture = simulate_structured_light(depth=size, height=size, width=size, patterns=m)
    a = capture["patterns"]
    b = capture["measurements"].reshape(m, -1).T
    truth = capture["ground_truth"].reshape(size, -1).T
    rows = []
    t0 = time.perf_counter()
    x = np.stack([nnls(a, ray)[0] for ray in b])
    rows.append(
        {
            "solver": "scipy.optimize.nnls per ray",
            "method": "nnls",
            "rays_solved": len(b),
            "seconds": time.perf_counter() - t0,
            "nrmse": float(np.linalg.norm(x - truth) / np.linalg.norm(truth)),
        }
    )
    print(rows[-1], flush=True)
    chosen = np.arange(len(b)) if lp_rays is None else np.linspace(0, len(b) - 1, lp_rays)
    chosen = chosen.round().astype(int)
    t0 = time.perf_counter()
    x = np.stack([cs_both_lp(a, b[i]) for i in chosen])
    seconds = (time.perf_counter() - t0) * len(b) / len(chosen)
    rows.append(
        {
            "solver": "scipy.optimize.linprog (HiGHS) per ray",
            "method": "cs_both",
            "rays_solved": len(chosen),
            "seconds": seconds,
            "nrmse": float(np.linalg.norm(x - truth[chosen]) / np.linalg.norm(truth[chosen])),
        }
    )
    print(rows[-1], flush=True)
    return rows


def attenuation_rows(size: int, sigma_t: float) -> list[dict]:
    from scenes import simulate_structured_light

    capture = simulate_structured_light(
        depth=size, height=size, width=size, patterns=size // 4, sigma_t=sigma_t
    )
    result = _job(capture, method="cs_both", attenuation={"sigma_t": sigma_t, "iterations": 6})
    att = result.report.model["attenuation"]
    rows = [
        {
            "pass": p["iteration"],
            "nrmse": p["nrmse"],
            "relative_change": p.get("relative_change", float("nan")),
            "self_consistent_residual": p.get("residual", float("nan")),
        }
        for p in att["iterations"]
    ]
    for row in rows:
        print(row, flush=True)
    return rows


def sigma_rows(seeds: tuple[int, ...] = (0, 1), noises: tuple[float, ...] = (0.0,)) -> list[dict]:
    """sigma_t estimated from a two-sided capture (patterns alternately from the left and the
    right), D = 32, 16 x 16 rays, m = 16, at largest optical depths 0.1 .. 2, with Gaussian
    noise of each `noises` fraction of the images' rms (its level given as recon.noise_sigma):
    the estimate's error and the corrected NRMSE against the result with the true sigma_t."""
    import jax.numpy as jnp

    from engine.operators.structured_light import attenuation_factors
    from scenes import simulate_structured_light

    sides = ["left", "right"] * 8
    rows = []
    for seed, noise in ((seed, noise) for noise in noises for seed in seeds):
        clear = simulate_structured_light(depth=32, height=16, width=16, patterns=16, seed=seed)
        unit = attenuation_factors(jnp.asarray(clear["ground_truth"]), 1.0, "left")
        for depth in (0.1, 0.5, 1.0, 2.0):
            sigma = depth / float(jnp.max(-jnp.log(unit)))
            capture = simulate_structured_light(
                depth=32,
                height=16,
                width=16,
                patterns=16,
                seed=seed,
                sigma_t=sigma,
                projector_from=sides,
            )
            recon = {}
            if noise > 0:
                clean = capture["measurements"].astype(np.float64)
                level = noise * float(np.sqrt(np.mean(clean**2)))
                noisy = clean + np.random.default_rng(seed + 100).normal(0, level, clean.shape)
                capture = {**capture, "measurements": noisy.astype(np.float32)}
                recon = {"noise_sigma": level}
            results = {}
            for label, given in (("estimated", None), ("true", sigma)):
                att = {"sigma_t": given, "iterations": 6, "projector_from": sides}
                t0 = time.perf_counter()
                results[label] = (
                    _job(capture, recon, method="cs_both", attenuation=att),
                    time.perf_counter() - t0,
                )
            est, seconds = results["estimated"]
            true = results["true"][0]
            found = est.report.model["attenuation"]["sigma_t"]
            uncorrected = _job(capture, recon, method="cs_both").report.metrics.nrmse
            gap = uncorrected - true.report.metrics.nrmse
            rows.append(
                {
                    "seed": seed,
                    "noise": noise,
                    "optical_depth": depth,
                    "sigma_t": sigma,
                    "estimated": found,
                    "sigma_error": found / sigma - 1,
                    "nrmse_estimated": est.report.metrics.nrmse,
                    "nrmse_true_sigma": true.report.metrics.nrmse,
                    "nrmse_ratio": est.report.metrics.nrmse / true.report.metrics.nrmse,
                    "nrmse_uncorrected": uncorrected,
                    # how much of the true sigma_t's correction the estimate gives
                    "correction_recovered": (uncorrected - est.report.metrics.nrmse) / gap,
                    "seconds_estimated": seconds,
                }
            )
            print(rows[-1], flush=True)
    return rows


def write_sigma_table(
    seeds: tuple[int, ...], noises: tuple[float, ...] = (0.0, 0.01, 0.03)
) -> None:
    """Part 6 alone:
    python -c 'from bench.structured_light import write_sigma_table as w; w((0, 1, 2, 3))'."""
    write_table(
        "structured_light_sigma",
        sigma_rows(seeds, noises),
        "Structured light: sigma_t estimated from patterns projected from two opposite sides",
        [
            "noise: Gaussian, that fraction of the images' rms, its level given as "
            "recon.noise_sigma (the penalised data term, for every job of the row).",
            "D = 32, 16 x 16 rays, m = 16 patterns alternately from the left and the right; "
            "cs_both with 6 attenuation passes; optical_depth: the largest along the projector's "
            "path; nrmse_uncorrected: cs_both without attenuation; correction_recovered: "
            "(uncorrected - estimated) / (uncorrected - true sigma_t) NRMSE; seconds_estimated: "
            "the whole job with the estimate.",
            "sigma_t is the value whose corrected density best explains the data through the "
            "attenuation it implies (engine.systems.structured_light.consistency_residual); the "
            "held-out prediction it replaced read seeds 0-1 2-43 % off (NRMSE up to 2.1x the "
            "true sigma_t's) and seeds 2-3 up to 100 % off (up to 143x), at 10-16 s a job. Near "
            "an exact fit the NRMSE moves a lot with sigma_t (seed 2: 13x at +9 %, 0.18x at "
            "+0.4 %): correction_recovered is the steadier figure.",
            "Scored on all 16 lines of rays (at least 256 rays, SIGMA_RAYS): with 4 lines, seeds "
            "2-3 at 1 % noise read up to 60 % off (NRMSE up to 2.9x the true sigma_t's).",
        ],
    )


def temporal_rows(size: int, frames: int) -> list[dict]:
    from scenes import simulate_structured_light

    rows = []
    for drift in (0.25, 1.0):
        capture = simulate_structured_light(
            depth=size, height=size, width=size, patterns=size // 4, frames=frames, drift=drift
        )
        for method, temporal, weight in (
            ("cs_both", "independent", 1.0),
            ("cs_both", "smooth", 0.3),
            ("cs_both", "smooth", 1.0),
            ("cs_3d", "independent", 1.0),
            ("cs_3d", "smooth", 1.0),
        ):
            result = _job(capture, method=method, temporal=temporal, temporal_weight=weight)
            rows.append(
                {
                    "method": method,
                    "drift_voxels_per_step": drift,
                    "temporal": temporal if temporal == "independent" else f"smooth {weight:g}",
                    "nrmse": result.report.metrics.nrmse,
                    "seconds": result.report.timings_s["engine"],
                }
            )
            print(rows[-1], flush=True)
    return rows


def main(quick: bool = False) -> int:
    size = 64 if quick else 128
    rows_1d = one_dimensional(8 if quick else 32)
    write_table(
        "structured_light_1d",
        rows_1d,
        "Structured light, 1-D smoke rays: D = 128, m = 32 (compression 1/4), noise-free",
        ["NRMSE per ray, median and worst over the rays; the seed's figures for its own ray."],
    )
    patterns = (size // 16, size // 4) if quick else tuple(size // k for k in (16, 8, 4, 2, 1))
    rows_volume = volume_table(size, patterns)
    write_table(
        "structured_light_volume",
        rows_volume,
        f"Structured light, {size}^3 smoke volume, random binary stripes, noise-free",
        ["seconds: the engine's whole time for the job (2-core CPU)."],
    )
    plot_error_against(
        "structured_light",
        rows_volume,
        "method",
        "compression",
        "nrmse",
        f"Structured light {size}^3: NRMSE against compression m/D",
    )
    ours = ours_in_fresh_process(size, size // 4)
    speed = [
        {
            "solver": "ours (engine, cs_both, batched ADMM)",
            "method": "cs_both",
            "rays_solved": size * size,
            "seconds": ours["engine_s"],
            "nrmse": ours["nrmse"],
        },
        *nnls_rows(size, size // 4, (100, 200, 500)),
        *baselines(size, size // 4, 64 if quick else None),
    ]
    for row in speed:
        row["time_ratio_to_ours"] = row["seconds"] / ours["engine_s"]
    write_table(
        "structured_light_speed",
        speed,
        f"Structured light speed: {size}^3, m = {size // 4}, the same capture",
        [
            f"ours: {ours['iterations']} ADMM iterations, compile {ours['compile_s']:.2f} s "
            f"(inside the engine time), peak resident memory {ours['peak_mb']:.0f} MB in a "
            f"fresh process, wall {ours['wall_s']:.2f} s for the engine call.",
            "scipy rows: one call per ray on the same float64 data; linprog solves the seed's "
            "CS-Both LP (min sum x + sum |Dx|, Ax = b, x >= 0).",
        ],
    )
    write_table(
        "structured_light_attenuation",
        attenuation_rows(size, 0.05),
        f"Structured light attenuation passes: {size}^3, m = {size // 4}, sigma_t 0.05",
        [
            "pass 0: solved without attenuation; each pass re-solves with the light lost along the "
            "projector and camera paths computed from the previous density."
        ],
    )
    write_sigma_table((0,) if quick else (0, 1, 2, 3))
    write_table(
        "structured_light_temporal",
        temporal_rows(32 if quick else 64, 4 if quick else 8),
        "Structured light over time: smooth coupling against independent solves",
        ["m = D/4 patterns per step, the same patterns every step."],
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
