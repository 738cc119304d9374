"""Speed against error on the SCI benchmark: our GAP-TV beside the numpy/scikit-image recipe.

    make bench        (or: .venv/bin/python -m bench.sci_gaptv)

Writes bench/results/sci_gaptv.md and .csv. Seconds per snapshot are after compile for ours
(compile is reported separately) and plain wall time for the numpy baseline.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.reference_gaptv_numpy import gap_tv_numpy
from bench.sci_data import PUBLISHED_GAPTV, REPO, SCENES, load_scene, protocol_metrics

RESULTS = REPO / "bench" / "results"


def _ours(scene: dict[str, np.ndarray], k: int, data_scale: float | None) -> tuple:
    import engine

    spec = {
        "model": {"system": "coded_exposure"},
        "recon": {"data_scale": data_scale, "prior": "tv"},
    }
    result = engine.reconstruct(spec, {"measurements": scene["meas"][k], "mask": scene["mask"]})
    return result.array, result.report


def _whole_recon_run(scene_name: str) -> float:
    """Wall time of one `recon run` from process start to exit, imports and compile included."""
    scene = load_scene(scene_name)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        np.save(tmp / "meas.npy", scene["meas"][:1])
        np.save(tmp / "mask.npy", scene["mask"])
        (tmp / "spec.json").write_text(
            json.dumps(
                {"model": {"system": "coded_exposure"}, "recon": {"data_scale": 255, "prior": "tv"}}
            )
        )
        t0 = time.perf_counter()
        subprocess.run(
            [
                sys.executable,
                "-m",
                "recon_cli.main",
                "run",
                str(tmp / "spec.json"),
                "--input",
                f"measurements={tmp / 'meas.npy'}",
                "--input",
                f"mask={tmp / 'mask.npy'}",
                "--out",
                str(tmp / "out"),
            ],
            check=True,
            capture_output=True,
            env={"RECON_JAX_CACHE_DIR": "off", "PATH": "/usr/bin:/bin"},
        )
        return time.perf_counter() - t0


def main(quick: bool = False) -> int:
    rows = []
    for name, snapshots in SCENES.items():
        scene = load_scene(name)
        ours, auto, ref, solve_s, compile_s, ref_s = [], [], [], [], [], []
        for k in range(snapshots):
            x, report = _ours(scene, k, 255.0)
            ours.append(x)
            solve_s.append(report.timings_s["solve"])
            compile_s.append(report.timings_s["compile"])
            auto.append(_ours(scene, k, None)[0])
            t0 = time.perf_counter()
            ref.append(gap_tv_numpy(scene["meas"][k] / 255.0, scene["mask"]) * 255.0)
            ref_s.append(time.perf_counter() - t0)
        truth = scene["orig"][: 8 * snapshots]
        psnr, ssim = protocol_metrics(np.concatenate(ours), truth)
        psnr_auto, _ = protocol_metrics(np.concatenate(auto), truth)
        psnr_ref, ssim_ref = protocol_metrics(np.concatenate(ref), truth)
        rows.append(
            {
                "scene": name,
                "snapshots": snapshots,
                "published_psnr": PUBLISHED_GAPTV[name][0],
                "published_ssim": PUBLISHED_GAPTV[name][1],
                "numpy_psnr": round(psnr_ref, 3),
                "numpy_ssim": round(ssim_ref, 4),
                "numpy_s_per_snapshot": round(float(np.mean(ref_s)), 3),
                "ours_psnr": round(psnr, 3),
                "ours_ssim": round(ssim, 4),
                "ours_s_per_snapshot": round(float(np.mean(solve_s)), 3),
                "ours_compile_s": round(float(max(compile_s)), 3),
                "ours_auto_scale_psnr": round(psnr_auto, 3),
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    whole = _whole_recon_run("drop40")

    RESULTS.mkdir(parents=True, exist_ok=True)
    with (RESULTS / "sci_gaptv.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    lines = [
        "# GAP-TV on the SCI benchmark (PSNR dB / SSIM, seconds per snapshot)",
        "",
        "| scene | published | numpy/scikit-image here | ours (JAX, float32) | ours, data scale "
        "estimated |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scene']} | {r['published_psnr']:.2f} / {r['published_ssim']:.3f} | "
            f"{r['numpy_psnr']:.2f} / {r['numpy_ssim']:.3f} in {r['numpy_s_per_snapshot']:.2f} s | "
            f"{r['ours_psnr']:.2f} / {r['ours_ssim']:.3f} in {r['ours_s_per_snapshot']:.2f} s "
            f"(+{r['ours_compile_s']:.2f} s compile once) | {r['ours_auto_scale_psnr']:.2f} |"
        )
    mean = lambda key: float(np.mean([r[key] for r in rows]))  # noqa: E731
    lines += [
        f"| mean | {mean('published_psnr'):.2f} | {mean('numpy_psnr'):.2f} | "
        f"{mean('ours_psnr'):.2f} | {mean('ours_auto_scale_psnr'):.2f} |",
        "",
        f"Whole `recon run` on Drop's first snapshot, process start to exit (imports, compile "
        f"with no persistent cache, solve, writing all outputs): {whole:.2f} s.",
        "",
        "Protocol: ../shared/data/sci/README.md (Drop and Runner first snapshot, Traffic all six; "
        "PSNR peak 1 on /255 unclipped output; scikit-image SSIM). Ours is given "
        "`data_scale: 255`, which is the protocol's /255; the last column lets the engine "
        "estimate the scale itself.",
    ]
    (RESULTS / "sci_gaptv.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
