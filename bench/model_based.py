"""The model-based systems of issue 5: coded strobing, multi-exposure deblurring, CS-LDS.

    .venv/bin/python -m bench model_based [--quick]

Time against SNR / PSNR with compression and noise swept; writes
bench/results/model_based_{strobing,multi_exposure,cs_lds}.{md,csv}. Seconds are solve time
after compile (the engine's report), on this machine.
"""

from __future__ import annotations

import numpy as np

from bench.report import write_table

PERIOD = 1 / 97.3


def _snr(x, truth) -> float:
    return float(20 * np.log10(np.linalg.norm(truth) / np.linalg.norm(x - truth)))


def strobing(quick: bool) -> None:
    import engine
    from scenes import simulate_coded_strobing

    rows = []
    for slots in (40,) if quick else (40, 80, 160):
        frames = 4000 // slots  # 2 s of 2 kHz slots at 2000/L fps
        for noise in (0.01,) if quick else (0.005, 0.01, 0.02):
            coded = simulate_coded_strobing(
                frames=frames, slots_per_frame=slots, period_seconds=PERIOD, seed=0, noise_rms=noise
            )
            sigma = float(coded.pop("noise_sigma"))
            strobe = simulate_coded_strobing(
                frames=frames,
                slots_per_frame=slots,
                period_seconds=PERIOD,
                seed=0,
                code="strobe",
                noise_sigma=sigma,
            )
            strobe.pop("noise_sigma")
            base = {"system": "coded_strobing", "slots_per_frame": slots, "slot_seconds": 1 / 2000}
            runs = {
                "coded, period searched in [1/150, 1/60] s": (
                    coded,
                    {"period_range_seconds": [1 / 150, 1 / 60]},
                ),
                "coded, period known": (coded, {"period_seconds": PERIOD}),
                "classical strobe, period known": (strobe, {"period_seconds": PERIOD}),
            }
            for label, (capture, extra) in runs.items():
                spec = {"model": {**base, **extra}, "recon": {"data_scale": 255.0}}
                result = engine.reconstruct(spec, capture)
                model = result.report.model
                rows.append(
                    {
                        "recipe": label,
                        "slots_per_frame": slots,
                        "fps": 2000 / slots,
                        "noise_rms_of_coded": noise,
                        "snr_db": _snr(result.array, capture["ground_truth"]),
                        "period_error_pct": 100 * abs(model["period_seconds"] - PERIOD) / PERIOD,
                        "harmonics_kept": len(model["harmonics_kept"]) - 1,
                        "seconds": result.report.timings_s["solve"],
                    }
                )
                print(rows[-1], flush=True)
    write_table(
        "model_based_strobing",
        rows,
        "Coded strobing: 16x16 px, 2 s of 0.5 ms slots, 4 harmonics of 97.3 Hz",
        [
            "Noise: Gaussian, a fraction of the coded measurements' rms; the classical strobe (one "
            "open slot per frame) gets the same absolute noise, hence far less signal."
        ],
    )


def multi_exposure(quick: bool) -> None:
    import engine
    from scenes import simulate_multi_exposure

    sets = {2: [9.0, 14.0], 3: [9.0, 11.0, 17.0], 4: [9.0, 11.0, 14.0, 17.0]}
    rows = []
    for k, lengths in sets.items() if not quick else [(4, sets[4])]:
        for noise in (0.01,) if quick else (0.005, 0.01, 0.02):
            cap = simulate_multi_exposure(
                blur_lengths_px=lengths, direction_deg=30.0, noise_rms=noise
            )
            spec = {
                "model": {
                    "system": "multi_exposure",
                    "blur_lengths_px": lengths,
                    "direction_deg": 30.0,
                },
                "recon": {"data_scale": 255.0},
            }
            joint = engine.reconstruct(spec, cap)
            singles = []
            for i, length in enumerate(lengths):
                for weight in (5e-4, 1e-3, 2e-3, 4e-3):
                    one = {
                        "model": {
                            "system": "multi_exposure",
                            "blur_lengths_px": [length],
                            "direction_deg": 30.0,
                        },
                        "recon": {"data_scale": 255.0, "weight": weight},
                    }
                    r = engine.reconstruct(
                        one,
                        {
                            "measurements": cap["measurements"][i : i + 1],
                            "ground_truth": cap["ground_truth"],
                        },
                    )
                    singles.append(r.report.metrics.psnr)
            est = engine.reconstruct(
                {
                    "model": {
                        "system": "multi_exposure",
                        "blur_lengths_px": "estimate",
                        "exposures": lengths,
                        "direction_deg": None,
                        "max_blur_px": 25.0,
                    },
                    "recon": {"data_scale": 255.0},
                },
                cap,
            )
            rows.append(
                {
                    "frames": k,
                    "lengths_px": " ".join(f"{v:g}" for v in lengths),
                    "noise_rms": noise,
                    "joint_tv_psnr": joint.report.metrics.psnr,
                    "best_single_psnr": max(singles),
                    "gain_db": joint.report.metrics.psnr - max(singles),
                    "estimated_motion_psnr": est.report.metrics.psnr,
                    "estimated_direction_deg": est.report.model["estimate"]["direction_deg"],
                    "joint_seconds": joint.report.timings_s["solve"],
                    "estimate_seconds": est.report.timings_s["solve"],
                }
            )
            print(rows[-1], flush=True)
    write_table(
        "model_based_multi_exposure",
        rows,
        "Multi-exposure deblurring: 64x64, direction 30 deg",
        [
            "Best single: each frame deconvolved alone with the same TV prior at its best of four "
            "weights; joint: the engine's default. Read noise grows as L_max / L_k "
            "(scenes.multi_exposure)."
        ],
    )


def cs_lds(quick: bool) -> None:
    import engine
    from scenes import simulate_cs_lds

    rows = []
    for compression in (50.0,) if quick else (10.0, 20.0, 50.0):
        for noise in (0.0,) if quick else (0.0, 0.01):
            cap = simulate_cs_lds(
                frames=60,
                height=64,
                width=64,
                compression=compression,
                support=150,
                noise_rms=noise,
            )
            gen = cap.pop("generator")
            spec = {
                "model": {
                    "system": "cs_lds",
                    "frame_shape": [64, 64],
                    "matrices_generator": gen.model_dump(),
                },
                "recon": {"data_scale": 255.0},
            }
            result = engine.reconstruct(spec, cap)
            rows.append(
                {
                    "compression": compression,
                    "noise_rms": noise,
                    "snr_db": _snr(result.array, cap["ground_truth"]),
                    "state_dim": result.report.model["state_dim"],
                    "support_rows": result.report.model["support_rows"],
                    "seconds": result.report.timings_s["solve"],
                }
            )
            print(rows[-1], flush=True)
    write_table(
        "model_based_cs_lds",
        rows,
        "CS-LDS: 64x64 dynamic texture, 60 frames, d = 10 (+ mean), 150 wavelet rows",
        ["The seed reports 24.9 dB at 20x and 20.4 dB at 50x."],
    )


def main(quick: bool = False) -> int:
    strobing(quick)
    multi_exposure(quick)
    cs_lds(quick)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
