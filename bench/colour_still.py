"""coded_exposure with model.bayer, one still snapshot: the colour image with its mosaic
reading denoised at its own noise estimate (engine.systems.coded_exposure_colour_still)
against the same without the denoising, and the time.

`python -m bench colour_still` (colour seeds 10-17, 64 and 128 px, RGGB, 0, 1 and 2 % noise,
about 2 minutes; --quick: seeds 10-11) writes bench/results/colour_still.md and .csv.
"""

from __future__ import annotations

import time
from unittest import mock

import numpy as np

from bench.report import write_table
from scenes.zoo_captures import psnr

SEEDS = tuple(range(10, 18))
NOISES = (0.0, 0.01, 0.02)


def rows(seeds: tuple[int, ...]) -> list[dict]:
    import engine
    from api_schemas import parse_spec
    from engine.systems import coded_exposure_colour
    from scenes.colour import colour_video, mosaic_capture

    spec = parse_spec({"model": {"system": "coded_exposure", "bayer": "RGGB"}})
    out = []
    for seed in seeds:
        size = 64 if seed < 14 else 128
        for noise in NOISES:
            video = colour_video(seed, 8, size, speed=0.0) * 255
            capture = mosaic_capture(video, "RGGB", seed, noise=noise)
            arrays = {"measurements": capture["measurements"], "mask": capture["mask"]}
            t0 = time.perf_counter()
            result = engine.reconstruct(spec, arrays)
            seconds = time.perf_counter() - t0
            with mock.patch.object(
                coded_exposure_colour, "mosaic_noise_sigma", lambda *a: (0.0, {"sigma": 0.0})
            ):
                kept = engine.reconstruct(spec, arrays)
            still = result.report.model["still_scene"]
            estimate = still.get("noise_sigma_estimate", {}).get("sigma", 0.0)
            meas = capture["measurements"].astype(np.float64)
            added = noise * float(np.sqrt(np.mean(meas**2)))
            scale = result.report.model["data_scale"]
            truth = capture["ground_truth"]
            out.append(
                {
                    "seed": seed,
                    "size": size,
                    "noise": noise,
                    "read_still": bool(still["used"]),
                    "noise_estimate_ratio": estimate * scale / added if added else float("nan"),
                    "denoised": bool(still.get("denoise", {}).get("used", False)),
                    "psnr_kept": psnr(kept.array, truth),
                    "psnr_denoised": psnr(result.array, truth),
                    "gain_db": psnr(result.array, truth) - psnr(kept.array, truth),
                    "seconds": seconds,
                }
            )
            print(out[-1], flush=True)
    return out


def main(quick: bool = False) -> None:
    table = rows(SEEDS[:2] if quick else SEEDS)
    noisy = [r for r in table if r["noise"] > 0]
    read = [r for r in noisy if r["denoised"]]
    gains = [r["gain_db"] for r in read]
    notes = [
        "Colour scenes of scikit-image's photographs held still (scenes.colour, T = 8, one "
        "snapshot under a random 0/1 code, RGGB); noise: Gaussian, that fraction of the "
        "mosaic's rms. psnr_kept: the same engine with the mosaic's noise estimate forced to "
        "zero (the still colour image from the reading as it is).",
        f"Noise read and the reading denoised on {len(read)} of {len(noisy)} noisy captures"
        + (
            f": {min(gains):+.2f} to {max(gains):+.2f} dB; noise-free captures denoised: "
            f"{sum(r['denoised'] for r in table if r['noise'] == 0)}"
            if gains
            else ""
        ),
        "Seconds: the whole job on this machine (the first one compiling).",
    ]
    write_table("colour_still", table, "coded_exposure colour: a still snapshot denoised", notes)
