"""coded_exposure, one snapshot, with and without the still-scene test
(engine.systems.coded_exposure_still): the gain over the held reading on every member of four
zoo samples, the motion scores, and whether the reading replaced the reconstruction; on the
noisy members the same given the noise level the zoo added (recon.noise_sigma), where a still
reading is denoised.

`python -m bench coded_exposure_still` (seeds 23, 2027, 100, 11, 18 members each, about 5
minutes; --quick: 23 alone) writes bench/results/coded_exposure_still.md and .csv. "Without"
is the same engine with the test's threshold at minus infinity (every reconstruction kept).
"""

from __future__ import annotations

import time
from unittest import mock

import numpy as np

from bench.report import write_table
from scenes import zoo
from scenes.zoo_captures import added_noise_sigma, case, psnr

SEEDS = (23, 2027, 100, 11)


def rows(seeds: tuple[int, ...]) -> list[dict]:
    import engine
    from api_schemas import parse_spec
    from engine.systems import coded_exposure_still

    out = []
    for seed in seeds:
        for member in zoo.sample(18, seed=seed):
            c = case("coded_exposure", member)
            spec = parse_spec({"model": c.model, "recon": c.recon})
            baseline = psnr(c.baseline, c.truth)
            t0 = time.perf_counter()
            result = engine.reconstruct(spec, c.arrays)
            seconds = time.perf_counter() - t0
            with mock.patch.object(coded_exposure_still, "MOTION_Z", -np.inf):
                kept = engine.reconstruct(spec, c.arrays)
            report = result.report.model["still_scene"]
            level = {"gain_with_level_db": np.nan, "gain_with_level_without_db": np.nan}
            if member.noise > 0:
                given = parse_spec(
                    {"model": c.model, "recon": {**c.recon, "noise_sigma": added_noise_sigma(c)}}
                )
                level["gain_with_level_db"] = (
                    psnr(engine.reconstruct(given, c.arrays).array, c.truth) - baseline
                )
                with mock.patch.object(coded_exposure_still, "MOTION_Z", -np.inf):
                    kept_given = engine.reconstruct(given, c.arrays)
                level["gain_with_level_without_db"] = psnr(kept_given.array, c.truth) - baseline
            out.append(
                {
                    "seed": seed,
                    "member": member.label(),
                    "baseline_psnr": baseline,
                    "gain_without_db": psnr(kept.array, c.truth) - baseline,
                    "gain_db": psnr(result.array, c.truth) - baseline,
                    "detail_z": report["motion_z"]["detail"],
                    "level_z": report["motion_z"]["level"],
                    "read_still": bool(report["used"]),
                    "noise_estimate_ratio": _estimate_ratio(result, c),
                    **level,
                    "seconds": seconds,
                }
            )
            print(out[-1], flush=True)
    return out


def _estimate_ratio(result, c) -> float:
    """The still reading's own noise estimate over the noise the zoo added (nan where there
    is none or no estimate)."""
    estimate = result.report.model["still_scene"].get("noise_sigma_estimate")
    if estimate is None or c.member.noise == 0:
        return float("nan")
    return estimate["sigma"] * float(result.report.model["data_scale"]) / added_noise_sigma(c)


def _spread(values: list[float]) -> str:
    return f"{min(values):+.2f} / {np.median(values):+.2f} / {max(values):+.2f}"


def main(quick: bool = False) -> None:
    seeds = SEEDS[:1] if quick else SEEDS
    table = rows(seeds)
    notes = [
        f"Zoo seeds {', '.join(map(str, seeds))}, 18 members each (48 x 48, T = 8, one "
        "snapshot): gain in PSNR over the held reading (snapshot / code sum), min / median / "
        f"max: without the test {_spread([r['gain_without_db'] for r in table])} dB, with it "
        f"{_spread([r['gain_db'] for r in table])} dB."
    ]
    for kind in ("static", "translate", "object"):
        part = [r for r in table if f"/{kind}/" in r["member"]]
        detail, level = ([r[f"{k}_z"] for r in part] for k in ("detail", "level"))
        notes.append(
            f"{kind}: {len(part)} members, read still {sum(r['read_still'] for r in part)}; "
            f"detail z {min(detail):+.2f} to {max(detail):+.2f}, level z {min(level):+.2f} to "
            f"{max(level):+.2f}; gain without "
            f"{_spread([r['gain_without_db'] for r in part])}, with "
            f"{_spread([r['gain_db'] for r in part])} dB"
        )
    noisy_still = [r for r in table if "/static/" in r["member"] and "/n0/" not in r["member"]]
    for family in ("natural", "shapes", "smooth"):
        part = [r for r in noisy_still if r["member"].startswith(family)]
        if not part:
            continue
        over_reading = [r["gain_with_level_db"] - r["gain_db"] for r in part]
        over_recon = [r["gain_with_level_db"] - r["gain_with_level_without_db"] for r in part]
        ratios = [r["noise_estimate_ratio"] for r in part]
        notes.append(
            f"noisy still {family} ({len(part)} members): the reading's own noise estimate "
            f"{min(ratios):.2f}-{max(ratios):.2f} x the noise added; the level given instead "
            f"{_spread(over_reading)} dB over that, and the reading denoised at the given "
            f"level {_spread(over_recon)} dB over the noise-aware reconstruction"
        )
    notes.append("Seconds per capture with the test, on this machine, the first compiling.")
    write_table(
        "coded_exposure_still",
        table,
        "coded_exposure: a still snapshot read as its reading (zoo, one snapshot)",
        notes,
    )
