"""p2c2 given recon.noise_sigma (engine.systems.p2c2_discrepancy): PSNR with and without the
level, and over the upsampled reading, on zoo members, and the time.

`python -m bench p2c2_noise` (seeds 300, 11, 100: 39 members, about 8 minutes; --quick: 300
alone) writes bench/results/p2c2_noise.md and .csv.
"""

from __future__ import annotations

import time

import numpy as np

from bench.report import write_table
from scenes import zoo
from scenes.zoo_captures import added_noise_sigma, case, psnr

SAMPLES = ((300, 12), (11, 9), (100, 18))


def rows(samples: tuple[tuple[int, int], ...]) -> list[dict]:
    import engine
    from api_schemas import parse_spec

    out = []
    for seed, count in samples:
        for member in zoo.sample(count, seed=seed):
            c = case("p2c2", member)
            sigma = added_noise_sigma(c)
            runs = {}
            for label, recon in (("without", {}), ("with", {"noise_sigma": sigma})):
                if label == "with" and not sigma:  # noise-free: 0 is inert, the same run
                    runs["with"] = runs["without"]
                    continue
                spec = parse_spec({"model": c.model, "recon": {**c.recon, **recon}})
                t0 = time.perf_counter()
                result = engine.reconstruct(spec, c.arrays)
                runs[label] = (result, time.perf_counter() - t0)
            without, with_level = (psnr(runs[k][0].array, c.truth) for k in ("without", "with"))
            base = psnr(c.baseline, c.truth)
            out.append(
                {
                    "seed": seed,
                    "member": member.label(),
                    "upsampled_psnr": base,
                    "without_psnr": without,
                    "with_noise_sigma_psnr": with_level,
                    "gain_db": with_level - without,
                    "iterations_without": runs["without"][0].report.model["iterations"],
                    "iterations_with": runs["with"][0].report.model["iterations"],
                    "seconds_without": runs["without"][1],
                    "seconds_with": runs["with"][1],
                }
            )
            print(out[-1], flush=True)
    return out


def _spread(values: list[float]) -> str:
    return f"{min(values):+.2f} / {np.median(values):+.2f} / {max(values):+.2f}"


def main(quick: bool = False) -> None:
    samples = SAMPLES[:1] if quick else SAMPLES
    table = rows(samples)
    gains = [r["gain_db"] for r in table]
    over = {
        k: [r[f"{k}_psnr"] - r["upsampled_psnr"] for r in table]
        for k in ("without", "with_noise_sigma")
    }
    write_table(
        "p2c2_noise",
        table,
        "p2c2: its GAP runs stopped at the noise given recon.noise_sigma (zoo)",
        [
            f"Zoo samples (seed, members): {', '.join(f'{s}: {n}' for s, n in samples)}; the "
            "level given is the noise the zoo added (noise-free members: the same run). With "
            f"against without the level, min / median / max: {_spread(gains)} dB. Over the "
            f"upsampled reading: without {_spread(over['without'])}, with "
            f"{_spread(over['with_noise_sigma'])}.",
            "Seconds per capture on this machine, the first including compilation.",
        ],
    )
