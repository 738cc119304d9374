"""Coded exposure with noise: the quality levels against PDHG-TV on the SCI scenes.

    .venv/bin/python -m bench sci_noise

Gaussian noise of 1 % and 3 % of the peak (255) added to each scene's first snapshot (seeded);
balanced and best with noise_sigma given and 'estimate'd, against PDHG-TV with the
discrepancy-principle weight (noise_sigma given). Writes bench/results/sci_noise.{md,csv}.
"""

from __future__ import annotations

import numpy as np

from bench.report import write_table
from bench.sci_data import SCENES, load_scene, protocol_metrics

LEVELS = (0.01, 0.03)
RECIPES = {
    "pdhg-tv, discrepancy weight (sigma given)": {"solver": "pdhg", "sigma": "given"},
    "balanced, sigma given": {"quality": "balanced", "sigma": "given"},
    "balanced, sigma estimated": {"quality": "balanced", "sigma": "estimate"},
    "best, sigma given": {"quality": "best", "sigma": "given"},
    "best, sigma estimated": {"quality": "best", "sigma": "estimate"},
}


def main(quick: bool = False) -> int:
    import engine

    rows = []
    scenes = {name: load_scene(name) for name in SCENES}
    for level in LEVELS:
        rng = np.random.default_rng(int(level * 1000))
        noisy = {
            name: s["meas"][0] + rng.normal(0.0, level * 255.0, s["meas"][0].shape)
            for name, s in scenes.items()
        }
        for recipe, options in RECIPES.items():
            recon = {k: v for k, v in options.items() if k != "sigma"}
            sigma = level * 255.0 if options["sigma"] == "given" else "estimate"
            row = {"noise": f"{level:.0%}", "recipe": recipe}
            seconds = []
            for name, scene in scenes.items():
                spec = {
                    "model": {"system": "coded_exposure"},
                    "recon": {"data_scale": 255.0, "noise_sigma": sigma, **recon},
                }
                result = engine.reconstruct(
                    spec, {"measurements": noisy[name], "mask": scene["mask"]}
                )
                short = name.rstrip("0123456789")
                row[short] = protocol_metrics(result.array, scene["orig"][:8])[0]
                seconds.append(result.report.timings_s["solve"])
            row["mean_psnr"] = float(np.mean([row[n.rstrip("0123456789")] for n in SCENES]))
            row["s_per_snapshot"] = float(np.mean(seconds))
            rows.append(row)
            print(row, flush=True)
    write_table(
        "sci_noise",
        rows,
        "Coded exposure with noise: quality levels against PDHG-TV (first snapshots)",
        [
            "Noise: Gaussian, standard deviation 1 % or 3 % of 255, added to the measurements "
            "of each scene's first snapshot (seed 10 and 30); PSNR by the benchmark protocol.",
            "Nothing was tuned on these noisy captures; the noise-aware step is the one the "
            "quality mode has used since issue 16 (x + A^T r / (A A^T + sigma^2 / level^2)).",
        ],
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
