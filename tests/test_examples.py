"""The examples/ scripts run as a lab would run them: the bulk-reprocessing script against the
real service, and the Slurm batch script's worker command on this machine."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import uuid
from pathlib import Path

from fastapi.testclient import TestClient
from redis import Redis

from recon_io.stores import open_store
from scenes import simulate_structured_light
from service.app import create_app
from service.settings import Settings
from tests.conftest import REPO, RunningService
from tests.service.uploads import capture_files


def test_the_bulk_reprocessing_script(service: RunningService, tmp_path: Path) -> None:
    tag = f"bulk-{uuid.uuid4().hex[:6]}"
    out = tmp_path / "bulk.csv"
    script = [sys.executable, "examples/bulk_reprocess.py", "--url", service.url]
    done = subprocess.run(
        [*script, "--tag", tag, "--count", "2", "--size", "24", "--out", str(out)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"wrote 4 rows to {out}" in done.stdout
    rows = list(csv.DictReader(out.open()))
    first = [r for r in rows if r["tag"] == tag]
    second = [r for r in rows if r["tag"] == f"{tag}-v2"]
    assert len(first) == len(second) == 2
    assert {r["parent"] for r in second} == {r["job"] for r in first}  # each from its capture
    assert all(r["state"] == "COMPLETE" and float(r["psnr"]) > 15 for r in rows)
    with service.client() as client:
        listed = client.get("/v1/jobs", params={"tag": f"{tag}-v2"}).json()["jobs"]
    assert sorted(j["id"] for j in listed) == sorted(r["job"] for r in second)


SBATCH = REPO / "examples" / "slurm" / "recon-worker.sbatch"


def test_the_slurm_worker_script_serves_the_queue(redis_url: str, tmp_path: Path) -> None:
    url = redis_url.rsplit("/", 1)[0] + "/14"
    Redis.from_url(url).flushdb()
    client = TestClient(create_app(Settings(redis_url=url, data_dir=tmp_path / "store")))
    capture = simulate_structured_light(depth=8, height=4, width=4, patterns=4)
    response = client.post(
        "/v1/jobs",
        data={"spec": json.dumps({"model": {"system": "structured_light", "method": "ls"}})},
        files=capture_files({r: capture[r] for r in ("measurements", "patterns")}),
    )
    job_id = response.json()["id"]
    env = {
        **os.environ,
        "REDIS_URL": url,
        "RECON_DATA_DIR": str(tmp_path / "store"),
        "RECON": f"{sys.executable} -m recon_cli.main",
        "RECON_WORKER_BURST": "1",  # exit once the queue is empty
        "SLURM_CPUS_PER_TASK": "2",
    }
    ran = subprocess.run(
        ["bash", str(SBATCH)], cwd=REPO, env=env, capture_output=True, text=True, timeout=300
    )
    assert ran.returncode == 0, ran.stdout + ran.stderr
    assert "recon-worker:" in ran.stdout and url.rsplit("@", 1)[-1] in ran.stdout
    assert open_store(tmp_path / "store").load_final(job_id)["state"] == "COMPLETE"
    assert client.get(f"/v1/jobs/{job_id}").json()["state"] == "COMPLETE"

    unset = {k: v for k, v in env.items() if k != "REDIS_URL"}
    refused = subprocess.run(
        ["bash", str(SBATCH)], cwd=REPO, env=unset, capture_output=True, text=True, timeout=60
    )
    assert refused.returncode != 0 and "set REDIS_URL to the shared Redis" in refused.stderr
