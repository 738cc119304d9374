"""Real processes: a canceled running job, a worker killed mid-solve (twice), Redis restarted
between enqueue and dequeue, and reprocessing a finished job's stored inputs."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from fastapi.testclient import TestClient
from redis import Redis
from rq.job import Job
from rq.job import JobStatus as RQStatus
from rq.serializers import JSONSerializer

from jobqueue.embedded import EmbeddedRedis
from scenes import simulate_structured_light
from service.app import create_app
from service.settings import Settings
from tests.conftest import REPO, RunningService

CAPTURE = simulate_structured_light(depth=32, height=16, width=16, patterns=8)
# a job that runs for many seconds and reports progress all along: a huge iteration count
LONG_SPEC = {
    "model": {"system": "structured_light", "method": "cs_both"},
    "recon": {"max_iter": 100000, "tol": 1e-300},
    "outputs": ["npy"],
}
SHORT_SPEC = {"model": {"system": "structured_light", "method": "ls"}, "outputs": ["npy"]}


def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def _files() -> list:
    return [
        (role, (f"{role}.npy", _npy(CAPTURE[role]), "application/octet-stream"))
        for role in ("measurements", "patterns", "ground_truth")
    ]


def _worker(
    redis_url: str, data_dir: Path, log: Path, *extra: str, **environment: str
) -> subprocess.Popen:
    env = {**os.environ, "REDIS_URL": redis_url, "RECON_DATA_DIR": str(data_dir), **environment}
    return subprocess.Popen(
        [sys.executable, "-m", "recon_cli.main", "worker", *extra],
        env=env,
        cwd=REPO,
        stdout=log.open("a"),
        stderr=subprocess.STDOUT,
    )


def _until(client, job_id: str, states: set[str], timeout_s: float = 120.0) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        status = client.get(f"/v1/jobs/{job_id}").json()
        if status["state"] in states:
            return status
        assert time.monotonic() < deadline, status
        time.sleep(0.3)


def _running(client, job_id: str) -> dict:
    deadline = time.monotonic() + 120
    while True:
        status = client.get(f"/v1/jobs/{job_id}").json()
        if status["state"] == "RUNNING" and status["progress"] > 0:
            return status
        assert time.monotonic() < deadline, status
        time.sleep(0.2)


def _client(redis_url: str, data_dir: Path, **settings) -> TestClient:
    return TestClient(create_app(Settings(redis_url=redis_url, data_dir=data_dir, **settings)))


def _fresh_db(redis_url: str, db: int) -> str:
    url = f"{redis_url.rsplit('/', 1)[0]}/{db}"
    Redis.from_url(url).flushdb()
    return url


def _submit(client, spec) -> str:
    response = client.post("/v1/jobs", data={"spec": json.dumps(spec)}, files=_files())
    assert response.status_code == 202, response.text
    return response.json()["id"]


def test_a_running_job_stops_when_canceled(redis_url: str, tmp_path: Path) -> None:
    url = _fresh_db(redis_url, 13)
    client = _client(url, tmp_path / "store")
    worker = _worker(url, tmp_path / "store", tmp_path / "worker.log")
    try:
        job_id = _submit(client, LONG_SPEC)
        _running(client, job_id)
        response = client.post(f"/v1/jobs/{job_id}/cancel")
        assert response.status_code == 202
        assert response.json()["state"] == "CANCELING"
        status = _until(client, job_id, {"CANCELED", "COMPLETE"}, timeout_s=30)
        assert status["state"] == "CANCELED"
        assert status["error"] is None  # canceled on request: not an error
        assert not list((tmp_path / "store" / "jobs" / job_id / "outputs").glob("result*"))
        # the worker is free again: the next job runs to the end
        assert _until(client, _submit(client, SHORT_SPEC), {"COMPLETE"})["state"] == "COMPLETE"
    finally:
        worker.kill()
        worker.wait()


def test_a_killed_worker_is_retried_once_then_system_error(redis_url: str, tmp_path: Path) -> None:
    url = _fresh_db(redis_url, 14)
    log = tmp_path / "worker.log"
    # as a context manager the app runs its lifespan: the sweeper that settles dead jobs (here
    # every second, and the heartbeat lapses 3 s after a kill: the defaults are 5 s and 10 s)
    with _client(url, tmp_path / "store", sweep_every_s=1.0) as client:
        job_id = _submit(client, LONG_SPEC)
        for attempt in (1, 2):
            worker = _worker(url, tmp_path / "store", log, RECON_WORKER_ALIVE_TTL_S="3")
            try:
                _running(client, job_id)
            finally:
                worker.kill()  # SIGKILL mid-solve: no chance to report anything
                worker.wait()
            if attempt == 1:
                # nobody asks the API: the sweeper alone puts the job back on the queue
                job = Job.fetch(job_id, connection=Redis.from_url(url), serializer=JSONSerializer)
                deadline = time.monotonic() + 60
                while job.get_status(refresh=True) != RQStatus.QUEUED:
                    assert time.monotonic() < deadline, job.get_status()
                    time.sleep(0.5)
                assert client.get(f"/v1/jobs/{job_id}").json()["state"] == "QUEUED"
            else:
                status = _until(client, job_id, {"SYSTEM_ERROR"}, timeout_s=60)
                assert status["error"]["title"] == "Worker lost"
                assert "on all 2 attempts" in status["error"]["detail"]


def test_queued_jobs_survive_a_redis_restart(tmp_path: Path) -> None:
    redis = EmbeddedRedis(tmp_path / "redis").start()
    try:
        client = _client(redis.url, tmp_path / "store")
        job_id = _submit(client, SHORT_SPEC)
        port = redis.port
        redis.stop()
        redis = EmbeddedRedis(tmp_path / "redis", port=port).start()  # append-only file replayed
        client = _client(redis.url, tmp_path / "store")
        assert client.get(f"/v1/jobs/{job_id}").json()["state"] == "QUEUED"
        worker = _worker(redis.url, tmp_path / "store", tmp_path / "worker.log", "--burst")
        assert worker.wait(timeout=180) == 0
        assert client.get(f"/v1/jobs/{job_id}").json()["state"] == "COMPLETE"
    finally:
        redis.stop()


def test_reprocess_runs_a_new_spec_on_the_stored_inputs(service: RunningService) -> None:
    with service.client() as client:
        first = _submit(client, SHORT_SPEC)
        assert _until(client, first, {"COMPLETE"})["state"] == "COMPLETE"
        spec = {**SHORT_SPEC, "model": {"system": "structured_light", "method": "cs_both"}}
        response = client.post(f"/v1/jobs/{first}/reprocess", json={"spec": spec, "tags": ["v2"]})
        assert response.status_code == 202, response.text
        second = response.json()["id"]
        assert response.json()["parent"] == first and response.json()["tags"] == ["v2"]
        assert _until(client, second, {"COMPLETE"})["state"] == "COMPLETE"
        report = client.get(f"/v1/jobs/{second}/outputs/report.json").json()
    assert report["model"]["method"] == "cs_both"
    inputs = service.data_dir / "jobs"
    a = (inputs / first / "inputs" / "measurements.npy").stat()
    b = (inputs / second / "inputs" / "measurements.npy").stat()
    assert a.st_ino == b.st_ino  # shared, not uploaded or copied again


def test_a_job_past_its_time_limit_ends_with_that_reason(redis_url: str, tmp_path: Path) -> None:
    url = _fresh_db(redis_url, 1)
    client = TestClient(
        create_app(Settings(redis_url=url, data_dir=tmp_path / "store", job_timeout_s=4))
    )
    worker = _worker(url, tmp_path / "store", tmp_path / "worker.log")
    try:
        job_id = _submit(client, LONG_SPEC)
        status = _until(client, job_id, {"SYSTEM_ERROR", "EXECUTOR_ERROR", "COMPLETE"})
        assert status["state"] == "SYSTEM_ERROR"
        assert status["error"]["title"] == "Timed out"
        assert "past its time limit of 4 s" in status["error"]["detail"]
        assert _until(client, _submit(client, SHORT_SPEC), {"COMPLETE"})["state"] == "COMPLETE"
    finally:
        worker.kill()
        worker.wait()


def test_a_full_disk_at_the_worker_ends_system_error_and_keeps_the_inputs(
    redis_url: str, tmp_path: Path
) -> None:
    url = _fresh_db(redis_url, 1)
    client = _client(url, tmp_path / "store")
    big = simulate_structured_light(depth=64, height=32, width=32, patterns=8)
    files = [
        (role, (f"{role}.npy", _npy(big[role]), "application/octet-stream"))
        for role in ("measurements", "patterns")
    ]
    response = client.post("/v1/jobs", data={"spec": json.dumps(SHORT_SPEC)}, files=files)
    job_id = response.json()["id"]
    env = {
        **os.environ,
        "REDIS_URL": url,
        "RECON_DATA_DIR": str(tmp_path / "store"),
        # no compile cache ("" was read as unset: this worker wrote to ~/.cache/recon/jax)
        "RECON_JAX_CACHE_DIR": "off",
    }
    # writes past 200 kB fail in the worker (EFBIG: Python ignores SIGXFSZ), as on a full
    # disk; the 262 kB result cannot be written
    worker = subprocess.Popen(
        ["prlimit", "--fsize=200000", sys.executable, "-m", "recon_cli.main", "worker", "--burst"],
        env=env,
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    assert worker.wait(timeout=180) == 0
    status = client.get(f"/v1/jobs/{job_id}").json()
    assert status["state"] == "SYSTEM_ERROR"
    assert status["error"]["title"] == "Storage failed"
    detail = status["error"]["detail"]
    assert detail.startswith("the worker could not read or write the job's files (")
    assert str(tmp_path) not in detail  # no server path in what a client is told
    outputs = tmp_path / "store" / "jobs" / job_id / "outputs"
    # a failed job has no outputs at all: none listed, none on disk to download
    assert status["outputs"] == []
    assert not outputs.exists() or list(outputs.iterdir()) == []
    assert client.get(f"/v1/jobs/{job_id}/outputs/result.npy").status_code == 404
    # nothing lost: the inputs are still there and the job can be run again
    assert sorted(p.name for p in (outputs.parent / "inputs").iterdir()) == [
        "measurements.npy",
        "patterns.npy",
    ]
