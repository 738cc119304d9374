"""`recon demo` (`make demo`): start the service, POST a simulated coded-exposure capture,
wait for it, download the outputs, print the PSNR against the simulated truth, stop."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from jobqueue.embedded import free_port
from recon_cli.client import Client
from scenes import simulate_coded_exposure


def _wait_healthy(client: Client, process: subprocess.Popen, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise RuntimeError("recon serve exited before it was ready; see its output above")
        try:
            if client.http.get("/v1/healthz").status_code == 200:
                return
        except Exception:
            pass
        time.sleep(0.2)
    raise RuntimeError("recon serve did not answer within 60 s")


def demo(out_dir: Path, stay: bool = False) -> int:
    """stay: keep the service (and its dashboard) up after the job, until Ctrl-C."""
    port = free_port()
    with tempfile.TemporaryDirectory(prefix="recon-demo-") as tmp:
        tmp = Path(tmp)
        serve = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "recon_cli.main",
                "serve",
                "--port",
                str(port),
                "--data-dir",
                str(tmp / "store"),
            ],
            start_new_session=True,
        )
        try:
            client = Client(f"http://127.0.0.1:{port}")
            _wait_healthy(client, serve)
            print(f"demo: dashboard at http://127.0.0.1:{port}/ (watch the job there)", flush=True)
            capture = simulate_coded_exposure(
                snapshots=2, frames_per_snapshot=8, height=128, width=128, seed=1
            )
            paths = {}
            for role, array in capture.items():
                paths[role] = tmp / f"{role}.npy"
                np.save(paths[role], array)
            spec = {
                "model": {"system": "coded_exposure"},
                "recon": {"data_scale": 255.0},
                "outputs": ["npy", "tiff", "preview"],
            }
            t0 = time.perf_counter()
            job = client.submit(spec, paths)
            print(f"demo: submitted job {job['id']} ({job['state']})", flush=True)
            status = client.wait(job["id"], timeout_s=600)
            elapsed = time.perf_counter() - t0
            if status["state"] != "COMPLETE":
                print(f"demo: job ended {status['state']}: {status.get('error')}", file=sys.stderr)
                return 1
            files = client.fetch(job["id"], out_dir, status["outputs"])
            _summary(out_dir, elapsed, files)
            if stay:
                print(
                    f"demo: the service stays up: http://127.0.0.1:{port}/#/jobs/{job['id']} "
                    "(Ctrl-C stops it)",
                    flush=True,
                )
                try:
                    serve.wait()
                except KeyboardInterrupt:
                    pass
        finally:
            serve.send_signal(signal.SIGINT)
            try:
                serve.wait(timeout=30)
            except subprocess.TimeoutExpired:
                serve.kill()
    return 0


def _summary(out_dir: Path, elapsed: float, files: list[Path]) -> None:
    report = json.loads((out_dir / "report.json").read_text())
    metrics = report["metrics"]
    print(
        f"demo: {report['system']} {report['result_shape']} reconstructed in {elapsed:.1f} s "
        f"(solve {report['timings_s']['solve']:.2f} s)"
    )
    print(
        f"demo: PSNR {metrics['psnr']:.2f} dB, SSIM {metrics['ssim']:.3f}, "
        f"NRMSE {metrics['nrmse']:.4f} against the simulated ground truth"
    )
    print("demo: outputs in " + str(out_dir.resolve()) + ": " + ", ".join(p.name for p in files))
