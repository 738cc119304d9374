"""Single-pixel camera images: time against PSNR for M/N from 1% to 50% at 256x256.

    .venv/bin/python -m bench single_pixel [--quick]

Hadamard-scrambled patterns through the fast Walsh-Hadamard operator (no matrix held), TV
prior, x >= 0; 1% noise. Peak memory is the process's resident peak after each run (it only
grows, so each row bounds that run). Writes bench/results/single_pixel.{md,csv,png}.
"""

from __future__ import annotations

import resource

from bench.report import plot_time_vs_error, write_table


def main(quick: bool = False) -> int:
    import engine
    from scenes import simulate_single_pixel

    rows = []
    ratios = (0.02,) if quick else (0.01, 0.02, 0.05, 0.1, 11000 / 65536, 0.25, 0.5)
    for prior in ("tv",) if quick else ("tv", "wavelet"):
        for ratio in ratios:
            capture = simulate_single_pixel(
                height=256, width=256, ratio=ratio, generator="hadamard_scrambled", noise_rms=0.01
            )
            gen = capture.pop("patterns_generator")
            spec = {
                "model": {
                    "system": "single_pixel",
                    "image_shape": [256, 256],
                    "patterns_generator": gen,
                    "prior": prior,
                },
                "recon": {"data_scale": 255.0},
            }
            result = engine.reconstruct(spec, capture)
            rows.append(
                {
                    "prior": prior,
                    "M": capture["measurements"].shape[0],
                    "M_over_N": ratio,
                    "psnr": result.report.metrics.psnr,
                    "ssim": result.report.metrics.ssim,
                    "seconds": result.report.timings_s["solve"],
                    "peak_memory_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                }
            )
            print(rows[-1], flush=True)
    write_table(
        "single_pixel",
        rows,
        "Single-pixel images, 256x256, Hadamard-scrambled, 1% noise, PDHG 1000 iterations",
        [
            "M = 1300 (2%) and 11000 (16.8%) are the seed's figures; no N x N or M x N matrix "
            "is held."
        ],
    )
    plot_time_vs_error(
        "single_pixel",
        [{**r, "error": 10 ** (-r["psnr"] / 20)} for r in rows],
        "prior",
        "seconds",
        "error",
        "Single-pixel 256x256: seconds against 10^(-PSNR/20)",
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
