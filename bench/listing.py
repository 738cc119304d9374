"""Listing at lab scale: GET /v1/jobs over 10^5 stored jobs, and `recon reprocess --tag` over
10^4 of them.

    .venv/bin/python -m bench listing [--quick]

Writes N job records (with spec and final state; 10^4 of them under one tag also with tiny
stored inputs) straight into a fresh store, starts its own redis-server and the API (uvicorn;
no worker, so reprocessed jobs stay queued), waits for the job index to be built, then times
pages of 50 with and without filters (p50 / p95 over repeated requests, page 2 by token
included), one request through the store scan the index replaces, and `recon reprocess --tag`
enqueueing every tagged job. Writes bench/results/listing.md.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime, timedelta
from pathlib import Path

import httpx
import numpy as np

from bench.report import write_table
from recon_cli.serve import api_command

REPO = Path(__file__).resolve().parents[1]
SYSTEMS = ["coded_exposure", "p2c2", "flexible_voxels", "structured_light", "single_pixel"]
FINALS = ["COMPLETE"] * 17 + ["EXECUTOR_ERROR", "CANCELED", "SYSTEM_ERROR"]
SPEC = {"model": {"system": "structured_light", "method": "ls"}}


def _fill_store(root: Path, jobs: int, tagged: int) -> str:
    """`jobs` records, the first `tagged` of them under one tag with stored inputs; the tag."""
    from api_schemas import parse_spec
    from scenes import simulate_structured_light

    spec_text = parse_spec(SPEC).model_dump_json()
    capture = simulate_structured_light(depth=8, height=2, width=2, patterns=4)
    start = datetime(2026, 1, 1, tzinfo=UTC)
    for n in range(jobs):
        job_id = f"{n:032x}"
        folder = root / "jobs" / job_id
        (folder / "inputs").mkdir(parents=True)
        tags = [f"run-{n % 100}", "bulk"] if n < tagged else [f"run-{n % 100}"]
        system = "structured_light" if n < tagged else SYSTEMS[n % len(SYSTEMS)]
        record = {
            "id": job_id,
            "owner": "anonymous",
            "tags": tags,
            "system": system,
            "created_at": (start + timedelta(seconds=7 * n)).isoformat(),
            "inputs_sha256": {},
        }
        (folder / "record.json").write_text(json.dumps(record))
        (folder / "spec.json").write_text(spec_text)
        final = {"state": FINALS[n % len(FINALS)], "updated_at": record["created_at"]}
        (folder / "final.json").write_text(json.dumps(final))
        if n < tagged:
            for role in ("measurements", "patterns"):
                np.save(folder / "inputs" / f"{role}.npy", capture[role])
    (root / "staging").mkdir(exist_ok=True)
    return "bulk"


def _percentiles(seconds: list[float]) -> tuple[float, float]:
    p50, p95 = np.percentile(np.asarray(seconds) * 1000.0, [50, 95])
    return float(p50), float(p95)


def _time_requests(client: httpx.Client, params: dict, repeats: int) -> list[float]:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        response = client.get("/v1/jobs", params=params)
        out.append(time.perf_counter() - t0)
        assert response.status_code == 200, response.text
        assert response.json()["jobs"], params
    return out


def run(jobs: int, tagged: int, repeats: int) -> tuple[list[dict], list[str]]:
    from jobqueue.embedded import EmbeddedRedis, free_port
    from jobqueue.job_index import JobIndex

    rows: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp, EmbeddedRedis(Path(tmp) / "redis") as redis:
        store = Path(tmp) / "store"
        t0 = time.perf_counter()
        tag = _fill_store(store, jobs, tagged)
        fill_s = time.perf_counter() - t0
        port = free_port()
        env = {**os.environ, "REDIS_URL": redis.url, "RECON_DATA_DIR": str(store)}
        log = Path(tmp) / "api.log"
        t0 = time.perf_counter()
        api = subprocess.Popen(
            api_command(port), env=env, cwd=REPO, stdout=log.open("w"), stderr=subprocess.STDOUT
        )
        url = f"http://127.0.0.1:{port}"
        try:
            from redis import Redis

            index = JobIndex(Redis.from_url(redis.url))
            with httpx.Client(base_url=url, timeout=600) as client:
                while True:
                    try:
                        if client.get("/v1/healthz").status_code == 200:
                            break
                    except httpx.HTTPError:
                        pass
                    time.sleep(0.2)
                up_s = time.perf_counter() - t0
                scan_t0 = time.perf_counter()
                scanned = client.get("/v1/jobs", params={"limit": 50})
                scan_s = time.perf_counter() - scan_t0 if not index.ready() else None
                assert scanned.status_code == 200
                while not index.ready():
                    time.sleep(0.2)
                ready_s = time.perf_counter() - t0
                page_two = client.get("/v1/jobs", params={"limit": 50}).json()["next_page_token"]
                cases = {
                    "no filter": {},
                    "no filter, page 2": {"page_token": page_two},
                    "tag (1 % of jobs)": {"tag": "run-7"},
                    "system (20 %)": {"system": "p2c2"},
                    "state COMPLETE (85 %)": {"state": "COMPLETE"},
                    "state CANCELED (5 %)": {"state": "CANCELED"},
                    "tag + system + state": {
                        "tag": "run-7",
                        "system": "structured_light",
                        "state": "COMPLETE",
                    },
                }
                for name, params in cases.items():
                    p50, p95 = _percentiles(
                        _time_requests(client, {"limit": 50, **params}, repeats)
                    )
                    rows.append({"listing": name, "p50_ms": p50, "p95_ms": p95})
            spec_file = Path(tmp) / "new-spec.json"
            spec_file.write_text(json.dumps(SPEC))
            t0 = time.perf_counter()
            command = [sys.executable, "-m", "recon_cli.main", "reprocess", str(spec_file)]
            done = subprocess.run(
                [*command, "--url", url, "--tag", tag, "--new-tag", "bulk-v2"],
                cwd=REPO,
                capture_output=True,
                text=True,
            )
            reprocess_s = time.perf_counter() - t0
            assert done.returncode == 0, done.stderr[-2000:]
        finally:
            api.terminate()
            api.wait(timeout=30)
        enqueued = done.stdout.count("\n")
    notes = [
        f"{jobs} stored jobs ({tagged} under the tag `bulk` with stored inputs), written in "
        f"{fill_s:.1f} s; pages of 50, {repeats} requests per row, this 2-core machine, the "
        "API in its own uvicorn process on loopback.",
        f"API up in {up_s:.1f} s; the job index built from the store {ready_s:.1f} s after "
        "the start (in a thread beside serving)."
        + (
            f" One page through the store scan the index replaces (served while the index "
            f"was being built): {scan_s:.2f} s."
            if scan_s is not None
            else ""
        ),
        f"`recon reprocess --tag bulk` over {tagged} jobs: {reprocess_s:.1f} s to enqueue "
        f"them all ({tagged / reprocess_s:.0f} jobs/s; {enqueued} lines printed).",
    ]
    return rows, notes


def main(quick: bool = False) -> int:
    jobs, tagged, repeats = (5_000, 500, 20) if quick else (100_000, 10_000, 100)
    rows, notes = run(jobs, tagged, repeats)
    for row in rows:
        print(row, flush=True)
    for note in notes:
        print(note, flush=True)
    write_table("listing", rows, f"GET /v1/jobs over {jobs} stored jobs", notes)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
