"""/metrics in Prometheus' text format: every family the operators scrape, with values that
follow what the service did."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from prometheus_client.parser import text_string_to_metric_families
from redis import Redis

from jobqueue.durations import record_durations
from jobqueue.job_index import JobIndex
from scenes import simulate_structured_light
from service.app import create_app
from service.settings import Settings
from tests.conftest import RunningService, running_service
from tests.service.uploads import capture_files

DB = 13
CAPTURE = {
    k: v
    for k, v in simulate_structured_light(depth=8, height=4, width=4, patterns=4).items()
    if k in ("measurements", "patterns")
}


def _samples(text: str) -> dict[tuple[str, tuple], float]:
    return {
        (s.name, tuple(sorted(s.labels.items()))): s.value
        for family in text_string_to_metric_families(text)
        for s in family.samples
    }


@pytest.fixture()
def client(redis_url: str, tmp_path: Path):
    url = redis_url.rsplit("/", 1)[0] + f"/{DB}"
    redis = Redis.from_url(url)
    redis.flushdb()
    with TestClient(create_app(Settings(redis_url=url, data_dir=tmp_path / "store"))) as client:
        deadline = time.monotonic() + 30
        while not JobIndex(redis).ready():
            assert time.monotonic() < deadline
            time.sleep(0.05)
        yield client, redis


def test_metrics_follow_submissions_queues_and_responses(client) -> None:
    client, redis = client
    files = capture_files(CAPTURE)
    sent = sum(len(part[1][1]) for part in files)
    spec = {"model": {"system": "structured_light", "method": "ls"}}
    response = client.post("/v1/jobs", data={"spec": json.dumps(spec)}, files=files)
    assert response.status_code == 202
    assert client.get("/v1/jobs/0123456789abcdef0123456789abcdef").status_code == 404
    scraped = client.get("/metrics")
    assert scraped.status_code == 200 and scraped.headers["content-type"].startswith("text/plain")
    samples = _samples(scraped.text)
    assert samples[("recon_jobs", (("state", "QUEUED"), ("system", "structured_light")))] == 1
    assert samples[("recon_jobs", (("state", "COMPLETE"), ("system", "structured_light")))] == 0
    assert samples[("recon_queue_depth", (("queue", "recon"),))] == 1
    assert samples[("recon_queue_depth", (("queue", "recon-gpu"),))] == 0
    assert samples[("recon_upload_bytes_total", ())] == sent
    assert samples[("recon_http_responses_total", (("status_class", "2xx"),))] >= 1
    assert samples[("recon_http_responses_total", (("status_class", "4xx"),))] == 1
    assert samples[("recon_workers_alive", ())] == 0  # none serves this database

    record_durations(redis, "p2c2", {"solve": 0.3, "total": 7.0})
    record_durations(redis, "p2c2", {"solve": 40.0, "total": 45.0})
    samples = _samples(client.get("/metrics").text)
    solve = (("stage", "solve"), ("system", "p2c2"))
    bucket = "recon_job_duration_seconds_bucket"
    assert samples[(bucket, (("le", "0.5"), *solve))] == 1
    assert samples[(bucket, (("le", "60.0"), *solve))] == 2
    assert samples[(bucket, (("le", "+Inf"), *solve))] == 2
    assert samples[("recon_job_duration_seconds_count", solve)] == 2
    assert samples[("recon_job_duration_seconds_sum", solve)] == pytest.approx(40.3)


OWN_DB = 8
TOTAL = ("recon_job_duration_seconds_count", (("stage", "total"), ("system", "coded_exposure")))


@pytest.fixture()
def own_service(redis_url: str, tmp_path: Path) -> Iterator[RunningService]:
    """An API and a worker of this test's own, on a database no other test uses: on the shared
    service the counters also moved with jobs other tests had left behind (CI once counted
    two finished jobs for this one, with no job of theirs still active)."""
    url = redis_url.rsplit("/", 1)[0] + f"/{OWN_DB}"
    Redis.from_url(url).flushdb()
    (tmp_path / "logs").mkdir()
    with running_service(url, tmp_path / "store", tmp_path / "logs") as running:
        yield running


def _count_when_recorded(http, timeout_s: float = 60.0) -> dict:
    """The samples once the job's durations are in (the worker records them just after it
    marks the job COMPLETE), or at the deadline."""
    deadline = time.monotonic() + timeout_s
    while True:
        samples = _samples(http.get("/metrics").text)
        if samples.get(TOTAL, 0) or time.monotonic() > deadline:
            return samples
        time.sleep(0.2)


def test_a_finished_job_is_counted_with_its_durations(own_service: RunningService) -> None:
    from scenes import simulate_coded_exposure
    from tests.service.uploads import wait_for_job

    capture = simulate_coded_exposure(snapshots=1, frames_per_snapshot=4, height=16, width=16)
    spec = {"model": {"system": "coded_exposure"}, "recon": {"prior": "tv"}}
    with own_service.client() as http:
        before = _samples(http.get("/metrics").text)
        job = http.post("/v1/jobs", data={"spec": json.dumps(spec)}, files=capture_files(capture))
        assert wait_for_job(http, job.json()["id"])["state"] == "COMPLETE"
        after = _count_when_recorded(http)
    assert before.get(TOTAL, 0) == 0 and after[TOTAL] == 1
    assert after[(TOTAL[0].replace("_count", "_sum"), TOTAL[1])] > 0
    done = ("recon_jobs", (("state", "COMPLETE"), ("system", "coded_exposure")))
    assert before.get(done, 0) == 0 and after[done] == 1
    assert after[("recon_workers_alive", ())] >= 1
