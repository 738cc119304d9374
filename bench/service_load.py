"""A load test on loopback: N small jobs over W workers, every one COMPLETE, none run twice.

    .venv/bin/python -m bench service_load [--quick]

Starts its own redis-server, the API (uvicorn) and W `recon worker` processes, POSTs N small
structured-light jobs from 8 client threads, polls GET /v1/jobs until all have ended, then
checks every job's outputs and the workers' logs (each job completed exactly once). Reports
throughput and the time from POST to COMPLETE (p50, p95; seen by polling every 0.2 s).
Writes bench/results/service_load.md.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import httpx
import numpy as np

from bench.report import write_table
from recon_cli.serve import api_command

REPO = Path(__file__).resolve().parents[1]


def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def run(jobs: int, workers: int) -> dict:
    from jobqueue.embedded import EmbeddedRedis, free_port
    from scenes import simulate_structured_light

    capture = simulate_structured_light(depth=16, height=8, width=8, patterns=8)
    files = {role: _npy(capture[role]) for role in ("measurements", "patterns")}
    spec = json.dumps(
        {"model": {"system": "structured_light", "method": "cs_both"}, "outputs": ["npy"]}
    )
    with tempfile.TemporaryDirectory() as tmp, EmbeddedRedis(Path(tmp) / "redis") as redis:
        env = {
            **os.environ,
            "REDIS_URL": redis.url,
            "RECON_DATA_DIR": f"{tmp}/store",
            "RECON_JAX_CACHE_DIR": f"{tmp}/jax-cache",
        }
        port = free_port()
        logs = [Path(tmp) / f"worker{i}.log" for i in range(workers)]
        procs = [
            subprocess.Popen(
                [sys.executable, "-m", "recon_cli.main", "worker"],
                env=env,
                cwd=REPO,
                stdout=log.open("w"),
                stderr=subprocess.STDOUT,
            )
            for log in logs
        ]
        procs.append(subprocess.Popen(api_command(port), env=env, cwd=REPO))
        url = f"http://127.0.0.1:{port}"
        try:
            for _ in range(300):
                try:
                    if httpx.get(url + "/v1/healthz").status_code == 200:
                        break
                except httpx.HTTPError:
                    time.sleep(0.1)
            client = httpx.Client(base_url=url, timeout=60)
            posted: dict[str, float] = {}

            def submit(_):
                body = [(r, (f"{r}.npy", b, "application/octet-stream")) for r, b in files.items()]
                t = time.perf_counter()
                response = httpx.post(url + "/v1/jobs", data={"spec": spec}, files=body, timeout=60)
                response.raise_for_status()
                return response.json()["id"], t

            t0 = time.perf_counter()
            with ThreadPoolExecutor(8) as pool:
                for job_id, t in pool.map(submit, range(jobs)):
                    posted[job_id] = t
            done: dict[str, float] = {}
            states: dict[str, str] = {}
            deadline = time.perf_counter() + 1800
            while len(done) < jobs and time.perf_counter() < deadline:
                token = None
                while True:
                    params = {"limit": 200, **({"page_token": token} if token else {})}
                    page = client.get("/v1/jobs", params=params).json()
                    now = time.perf_counter()
                    for job in page["jobs"]:
                        if job["state"] in ("COMPLETE", "EXECUTOR_ERROR", "SYSTEM_ERROR"):
                            done.setdefault(job["id"], now)
                            states[job["id"]] = job["state"]
                    token = page["next_page_token"]
                    if not token:
                        break
                time.sleep(0.2)
            wall = time.perf_counter() - t0
        finally:
            for proc in procs:
                proc.terminate()
            for proc in procs:
                proc.wait(timeout=30)
        completed_lines = sum(log.read_text().count("Successfully completed") for log in logs)
        outputs_ok = sum(
            sorted(p.name for p in (Path(tmp) / "store" / "jobs" / j / "outputs").iterdir())
            == ["report.json", "result.npy"]
            for j in posted
        )
    latency = np.array([done[j] - posted[j] for j in posted if j in done])
    return {
        "jobs": jobs,
        "workers": workers,
        "complete": sum(s == "COMPLETE" for s in states.values()),
        "runs_logged": completed_lines,
        "outputs_ok": outputs_ok,
        "wall_s": wall,
        "jobs_per_s": jobs / wall,
        "p50_s": float(np.percentile(latency, 50)),
        "p95_s": float(np.percentile(latency, 95)),
    }


def main(quick: bool = False) -> int:
    row = run(40 if quick else 200, 2 if quick else 4)
    print(row, flush=True)
    write_table(
        "service_load",
        [row],
        "Service load on loopback: small structured-light jobs (cs_both, 16x8x8)",
        [
            "runs_logged: 'Successfully completed' lines over all worker logs (each job once); "
            "outputs_ok: jobs whose outputs folder holds exactly report.json and result.npy.",
            "Latency: POST sent to COMPLETE first seen by a 0.2 s poll of GET /v1/jobs; the "
            "first jobs include each worker's JAX start-up and compile.",
        ],
    )
    ok = row["complete"] == row["jobs"] == row["runs_logged"] == row["outputs_ok"]
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
