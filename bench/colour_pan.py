"""coded_exposure with model.bayer, one moving snapshot: auto (the colour GAP, and the panning
candidate that replaces it where it predicts a held-out tenth better; engine.systems.
coded_exposure_colour_panning) against the colour GAP alone (recon.quality fast), on colour pans
and on colour objects crossing a still scene, with the time.

`python -m bench colour_pan` (pans: colour seeds 10-15, the tests' and bench real_captures',
and 24-35, fresh; objects: scenes.colour.colour_object_video seeds 0-19; 64 x 64, T = 8, the
four Bayer patterns, 0 and 1 % noise; about 8 minutes; --quick: 4 of each) writes
bench/results/colour_pan.md and .csv.
"""

from __future__ import annotations

import time

import numpy as np

from bench.report import write_table
from scenes.zoo_captures import psnr

PAN_SEEDS = (*range(10, 16), *range(24, 36))
OBJECT_SEEDS = tuple(range(20))
PATTERNS = ("RGGB", "GRBG", "GBRG", "BGGR")


def _capture(kind: str, seed: int):
    from scenes.colour import colour_object_video, colour_video, mosaic_capture

    pattern = PATTERNS[seed % 4]
    if kind == "pan":
        speed = [0.5, 1, 2][seed % 3]
        angle = np.deg2rad(40 * seed)
        video = colour_video(seed, 8, 64, speed=speed, direction_deg=40 * seed)
        velocity = speed * np.array([np.sin(angle), np.cos(angle)])
    else:
        video, velocity = colour_object_video(seed)
    capture = mosaic_capture(video * 255, pattern, seed, noise=[0.0, 0.01][seed % 2])
    return pattern, capture, velocity


def rows(pans: tuple[int, ...], objects: tuple[int, ...]) -> list[dict]:
    import engine
    from api_schemas import parse_spec

    out = []
    for kind, seeds in (("pan", pans), ("object", objects)):
        for seed in seeds:
            pattern, capture, velocity = _capture(kind, seed)
            truth = capture["ground_truth"]
            results = {}
            for quality in ("fast", "auto"):
                spec = parse_spec(
                    {
                        "model": {"system": "coded_exposure", "bayer": pattern},
                        "recon": {"quality": quality},
                    }
                )
                t0 = time.perf_counter()
                result = engine.reconstruct(spec, capture)
                results[quality] = (result, time.perf_counter() - t0)
            (fast, fast_s), (auto, auto_s) = results["fast"], results["auto"]
            pan = auto.report.model["global_translation"]
            found = pan.get("velocity_px")
            out.append(
                {
                    "kind": kind,
                    "seed": seed,
                    "pattern": pattern,
                    "true_velocity_px": [round(float(v), 2) for v in velocity],
                    "replaced": bool(pan["used"]),
                    "velocity_px": found if found is not None else "",
                    "z": round(float(pan.get("z", np.nan)), 2),
                    "psnr_gap": psnr(fast.array, truth),
                    "psnr_auto": psnr(auto.array, truth),
                    "gain_db": psnr(auto.array, truth) - psnr(fast.array, truth),
                    "seconds_gap": fast_s,
                    "seconds_auto": auto_s,
                }
            )
            print(out[-1], flush=True)
    return out


def main(quick: bool = False) -> None:
    table = rows(PAN_SEEDS[:4] if quick else PAN_SEEDS, OBJECT_SEEDS[:4] if quick else OBJECT_SEEDS)
    notes = []
    for kind in ("pan", "object"):
        part = [r for r in table if r["kind"] == kind]
        gains = [r["gain_db"] for r in part]
        used = [r["gain_db"] for r in part if r["replaced"]]
        notes.append(
            f"{kind}s: replaced on {len(used)} of {len(part)}; gain over the colour GAP alone "
            f"min {min(gains):+.2f} / median {float(np.median(gains)):+.2f} / max "
            f"{max(gains):+.2f} dB; seconds a capture median "
            f"{float(np.median([r['seconds_auto'] for r in part])):.1f} (the GAP alone "
            f"{float(np.median([r['seconds_gap'] for r in part])):.1f})"
        )
    notes.append(
        "Colour scenes: scenes.colour (pans of scikit-image's colour photographs at 0.5, 1 and "
        "2 px a sub-frame; a third-of-the-frame square of another photograph crossing a still "
        "one); one snapshot under a random 0/1 code; seconds: the whole job on this machine "
        "(the first one compiling)."
    )
    write_table("colour_pan", table, "coded_exposure colour: the panning candidate", notes)
