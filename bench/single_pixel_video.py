"""Single-pixel video (CS-MUVI): time against PSNR, flow-coupled against frame by frame.

    .venv/bin/python -m bench single_pixel_video [--quick]

Scene: scenes.simulate_single_pixel_video (a textured disc crossing a textured background,
1.5 px per frame), dual-scale patterns, noise-free. Rows: the seed's 128x128x61 from about
16384 measurements (268 per frame, 61 x 268 = 16348: F must divide M), and 64x64x16 at M/N per
frame from 1% to 50%. Frame by frame is each window alone (PDHG + TV from its preview) at the
better of two TV weights, so the baseline is not handicapped by a weight picked for stills.
Writes bench/results/single_pixel_video.{md,csv,png}.
"""

from __future__ import annotations

from bench.report import plot_time_vs_error, write_table

INDEPENDENT_WEIGHTS = (2e-3, 8e-3)


def _run(capture: dict, model: dict, video: str, weight: float | None = None):
    import engine

    recon = {"data_scale": 255.0} | ({} if weight is None else {"weight": weight})
    spec = {"model": {**model, "video": video}, "recon": recon}
    result = engine.reconstruct(spec, capture)
    return result.report.metrics.psnr, result.report.timings_s["engine"]


def main(quick: bool = False) -> int:
    from scenes import simulate_single_pixel_video

    cases = [(64, 16, 256, 4)] if quick else [(128, 61, 268, 8)]
    if not quick:
        cases += [(64, 16, round(r * 4096), 4) for r in (0.01, 0.02, 0.05, 0.1, 0.25, 0.5)]
    rows = []
    for size, frames, per_frame, block in cases:
        capture = simulate_single_pixel_video(size, size, frames, per_frame, block)
        gen = capture.pop("patterns_generator")
        model = {
            "system": "single_pixel",
            "image_shape": [size, size],
            "frames": frames,
            "patterns_generator": gen,
        }
        flow_psnr, flow_s = _run(capture, model, "flow")
        alone = [_run(capture, model, "independent", w) for w in INDEPENDENT_WEIGHTS]
        best = max(range(len(alone)), key=lambda i: alone[i][0])
        common = {
            "video": f"{size}x{size}x{frames}",
            "M": frames * per_frame,
            "M_over_N_per_frame": per_frame / size**2,
            "block": block,
        }
        rows.append({**common, "method": "CS-MUVI (flow)", "psnr": flow_psnr, "seconds": flow_s})
        rows.append(
            {
                **common,
                "method": f"frame by frame (TV {INDEPENDENT_WEIGHTS[best]:g})",
                "psnr": alone[best][0],
                "seconds": alone[best][1],
            }
        )
        print(rows[-2], rows[-1], f"gain {flow_psnr - alone[best][0]:+.2f} dB", flush=True)
    write_table(
        "single_pixel_video",
        rows,
        "Single-pixel video, dual-scale patterns, noise-free: CS-MUVI against frame by frame",
        [
            "CS-MUVI: least-squares previews, flow on their 3-frame mean, flow-coupled TV by "
            "ADMM, then 3 more rounds of flow on the last video and a solve.",
            "seconds: the engine's whole time on this 2-core CPU (previews, flow, compile of "
            "each round and solves).",
        ],
    )
    plot_time_vs_error(
        "single_pixel_video",
        [{**r, "error": 10 ** (-r["psnr"] / 20)} for r in rows],
        "method",
        "seconds",
        "error",
        "Single-pixel video: seconds against 10^(-PSNR/20)",
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
