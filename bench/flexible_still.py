"""flexible_voxels given recon.noise_sigma (engine.systems.flexible_voxels_still): PSNR with and
without the level on the zoo's still and crossing-object members, and the time.

`python -m bench flexible_still` (seeds 100, 11, 23, 2027, about 7 minutes; --quick: 100
alone) writes bench/results/flexible_still.md and .csv.
"""

from __future__ import annotations

import time

import numpy as np

from bench.report import write_table
from scenes import zoo
from scenes.zoo_captures import added_noise_sigma, case, psnr

SEEDS = (100, 11, 23, 2027)


def rows(seeds: tuple[int, ...]) -> list[dict]:
    import engine
    from api_schemas import parse_spec

    out = []
    for seed in seeds:
        for member in zoo.sample(18, seed=seed):
            if member.motion == "translate":
                continue
            c = case("flexible_voxels", member)
            runs = {}
            for label, recon in (("without", {}), ("with", {"noise_sigma": added_noise_sigma(c)})):
                spec = parse_spec({"model": c.model, "recon": {**c.recon, **recon}})
                t0 = time.perf_counter()
                result = engine.reconstruct(spec, c.arrays)
                runs[label] = (result, time.perf_counter() - t0)
            report = runs["with"][0].report.model["still_denoise"]
            without, with_level = (psnr(runs[k][0].array, c.truth) for k in ("without", "with"))
            out.append(
                {
                    "member": member.label(),
                    "reading_psnr": without,
                    "with_noise_sigma_psnr": with_level,
                    "gain_db": with_level - without,
                    "denoised": bool(report["used"]),
                    "weight": report.get("weight", 0.0),
                    "seconds_without": runs["without"][1],
                    "seconds_with": runs["with"][1],
                }
            )
            print(out[-1], flush=True)
    return out


def main(quick: bool = False) -> None:
    seeds = SEEDS[:1] if quick else SEEDS
    table = rows(seeds)
    gains = {
        kind: [
            r["gain_db"] for r in table if f"/{kind}/" in r["member"] and "/n0/" not in r["member"]
        ]
        for kind in ("static", "object")
    }
    write_table(
        "flexible_still",
        table,
        "flexible_voxels: the still pixels denoised given recon.noise_sigma (zoo, F = 1)",
        [
            f"Zoo seeds {', '.join(map(str, seeds))}: the still and crossing-object members; "
            "the level given is the noise the zoo added. Noisy still members: gain "
            f"{min(gains['static']):+.2f} / {np.median(gains['static']):+.2f} / "
            f"{max(gains['static']):+.2f} dB min / median / max; noisy crossing objects "
            f"{min(gains['object']):+.2f} / {np.median(gains['object']):+.2f} / "
            f"{max(gains['object']):+.2f}. Noise-free members are left as read (sigma 0).",
            "Seconds per capture on this machine, the first including compilation.",
        ],
    )
