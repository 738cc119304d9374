"""multi_exposure with the blur read from the frames: blur_lengths_px 'estimate' from the
exposures alone, beside the engine given the true lengths, on the scene zoo.

Per member: the gain over the zoo's baseline (the best single-frame Tikhonov deconvolution at
its best weight) with the true lengths and with the estimated ones, the lengths read (the
first box; the truth is 5 px), the alignment the estimate kept and the seconds it took.

`python -m bench multi_exposure_estimate` (zoo seeds 100, 11 and 41, 18 / 18 / 9 members,
direction given, about 8 minutes; --quick: seed 41's first 9) writes
bench/results/multi_exposure_estimate.md, .csv.
"""

from __future__ import annotations

import time

import numpy as np

from bench.report import write_table
from scenes import zoo
from scenes.zoo_captures import case, psnr

EXPOSURES = [5.0, 9.0, 14.0]  # the zoo's boxes (scenes.zoo_captures.multi_exposure), 1 px/unit
SAMPLES = ((100, 18), (11, 18), (41, 9))


def rows(samples) -> list[dict]:
    import engine
    from api_schemas import parse_spec

    out = []
    for seed, members in samples:
        for member in zoo.sample(18, seed=seed)[:members]:
            c = case("multi_exposure", member)
            base = psnr(c.baseline, c.truth)
            given = engine.reconstruct(parse_spec({"model": c.model}), c.arrays)
            model = {
                "system": "multi_exposure",
                "blur_lengths_px": "estimate",
                "exposures": EXPOSURES,
                "direction_deg": member.direction_deg,
            }
            t0 = time.perf_counter()
            found = engine.reconstruct(parse_spec({"model": model}), c.arrays)
            seconds = time.perf_counter() - t0
            estimate = found.report.model["estimate"]
            out.append(
                {
                    "seed": seed,
                    "member": member.label(),
                    "given_gain_db": psnr(given.array, c.truth) - base,
                    "estimated_gain_db": psnr(found.array, c.truth) - base,
                    "first_length_px": estimate["blur_lengths_px"][0],
                    "direction_deg": estimate["direction_deg"],
                    "alignment": estimate.get("alignment"),
                    "seconds": seconds,
                }
            )
            print(out[-1], flush=True)
    return out


def main(quick: bool = False) -> None:
    table = rows(((41, 9),) if quick else SAMPLES)
    notes = [
        "Gains over the zoo's baseline (the best single-frame Tikhonov deconvolution, its "
        "weight chosen with the ground truth); given: the engine with the true blur lengths; "
        "estimated: blur_lengths_px 'estimate' from the exposures (5, 9, 14), direction "
        "given; first_length_px: the first box read (truth 5); seconds: the estimated run.",
    ]
    for family in ("natural", "shapes", "smooth"):
        part = [r for r in table if r["member"].startswith(family)]
        short = [r["given_gain_db"] - r["estimated_gain_db"] for r in part]
        gains = [r["estimated_gain_db"] for r in part]
        notes.append(
            f"{family} ({len(part)} members): estimated {min(gains):+.2f} to "
            f"{max(gains):+.2f} dB (median {np.median(gains):+.2f}), short of the true "
            f"lengths' gain by at most {max(short):.2f} dB, by at most 0.5 dB on "
            f"{sum(s <= 0.5 for s in short)} of {len(part)}"
        )
    write_table(
        "multi_exposure_estimate",
        table,
        "multi_exposure: blur lengths estimated from the exposures against the true lengths (zoo)",
        notes,
    )
