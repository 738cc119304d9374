"""SCICO (a maintained JAX imaging library) on the SCI scenes, beside ours.

SCICO pins an older JAX than this project, so it gets an environment of its own
(bench/.scico-venv, built on first use from the package index pip is configured with) and the
capture as files; bench/scico_runner.py solves there and hands the video back.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from bench.sci_data import protocol_metrics

ENV = Path(__file__).resolve().parent / ".scico-venv"
RUNNER = Path(__file__).resolve().parent / "scico_runner.py"
REQUIREMENTS = ("scico==0.0.7", "jax<=0.8.1", "jaxlib<=0.8.1")
# swept on Drop's first snapshot (lam, the TV weight on the [0, 1] scale; rho = 10 lam)
LAMBDAS = (0.003, 0.01, 0.03)
MAXITER, CG_MAXITER = 60, 10


def environment() -> Path:
    python = ENV / "bin" / "python"
    if not python.exists():
        subprocess.run([sys.executable, "-m", "venv", str(ENV)], check=True)
        subprocess.run([str(python), "-m", "pip", "install", "-q", *REQUIREMENTS], check=True)
    return python


def solve(scene: dict, snapshots: int, lam: float) -> tuple[float, float]:
    """PSNR by the protocol over the first `snapshots`, and SCICO's seconds per snapshot."""
    python = environment()
    with tempfile.TemporaryDirectory() as tmp:
        source, target = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        np.savez(
            source,
            meas=np.asarray(scene["meas"][:snapshots], np.float32) / 255.0,
            mask=np.asarray(scene["mask"], np.float32),
            lam=lam,
            rho=10 * lam,
            maxiter=MAXITER,
            cg_maxiter=CG_MAXITER,
        )
        subprocess.run([str(python), str(RUNNER), str(source), str(target)], check=True)
        out = np.load(target)
        x, seconds = out["x"], out["seconds"]
    psnr = protocol_metrics(x * 255.0, scene["orig"][: 8 * snapshots])[0]
    return psnr, float(np.mean(seconds))


def best_lambda(scene: dict) -> tuple[float, dict[float, float]]:
    scores = {lam: solve(scene, 1, lam)[0] for lam in LAMBDAS}
    return max(scores, key=scores.get), scores


def main(quick: bool = False) -> int:
    """`python -m bench sci_scico`: SCICO's ADMM-TV, the numpy/scikit-image GAP-TV recipe and
    our levels on the same captures (the protocol's snapshots)."""
    import time

    from bench.reference_gaptv_numpy import gap_tv_numpy
    from bench.report import write_table
    from bench.sci_data import SCENES, load_scene
    from bench.sci_priors import _row, run_recipe

    scenes = {name: load_scene(name) for name in SCENES}
    protocol = (lambda _: 1) if quick else (lambda name: SCENES[name])
    lam, scores = best_lambda(scenes["drop40"])
    print("SCICO lambda sweep on Drop:", scores, flush=True)
    rows = []
    psnrs, seconds = [], []
    for name, scene in scenes.items():
        psnr, s = solve(scene, protocol(name), lam)
        psnrs.append(psnr)
        seconds += [s] * protocol(name)
    label = f"SCICO 0.0.7 ADMM, TV (l21 of finite differences) + x >= 0, lam {lam:g}, "
    label += f"rho {10 * lam:g}, {MAXITER} iterations, CG {CG_MAXITER}"
    rows.append(_row(label, psnrs, float(np.mean(seconds))))
    psnrs, seconds = [], []
    for name, scene in scenes.items():
        out = []
        for k in range(protocol(name)):
            t0 = time.perf_counter()
            out.append(gap_tv_numpy(scene["meas"][k] / 255.0, scene["mask"]) * 255.0)
            seconds.append(time.perf_counter() - t0)
        psnrs.append(protocol_metrics(np.concatenate(out), scene["orig"][: 8 * len(out)])[0])
    rows.append(_row("numpy/scikit-image GAP-TV recipe", psnrs, float(np.mean(seconds))))
    for quality in ("fast", "best"):
        psnrs, seconds = run_recipe(scenes, {"quality": quality}, protocol)
        rows.append(_row(f"ours, quality {quality}", psnrs, float(np.mean(seconds))))
    for row in rows:
        print(row, flush=True)
    write_table(
        "sci_scico",
        rows,
        "Coded exposure: SCICO, the numpy recipe and ours on the same captures",
        [
            "Same captures (the protocol's snapshots), same 2-core CPU, seconds per snapshot "
            "after compilation for every JAX row (SCICO's solve first runs two iterations on "
            "the same shapes).",
            f"SCICO's lam from {', '.join(f'{v:g}' for v in LAMBDAS)} on Drop's first snapshot "
            f"(PSNR {', '.join(f'{v:.2f}' for v in scores.values())}); 150 iterations instead "
            "of 60 gave Drop 33.68 dB instead of 33.62 at twice the time.",
        ],
    )
    return 0
