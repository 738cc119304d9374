"""What the dashboard reads besides the jobs API: the page and its files, the systems' roles,
a job's spec as run, the live preview, and POST /v1/jobs/{id}/finish; against the app in this
process on its own Redis database (no worker, so a job is queued until a test moves it)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from redis import Redis
from rq.job import Job
from rq.job import JobStatus as RQStatus
from rq.serializers import JSONSerializer

from api_schemas.spec import SYSTEMS
from jobqueue.connection import alive_key, finish_key, live_preview_key
from scenes import simulate_structured_light
from service.app import create_app
from service.auth import add_key
from service.settings import Settings
from tests.service.uploads import capture_files

CAPTURE = simulate_structured_light(depth=8, height=4, width=4, patterns=4)
SPEC = {"model": {"system": "structured_light", "method": "ls"}}
DB = 11


@pytest.fixture()
def redis(redis_url: str) -> Redis:
    connection = Redis.from_url(redis_url.rsplit("/", 1)[0] + f"/{DB}")
    connection.flushdb()
    return connection


def _client(redis_url: str, tmp_path: Path, **settings) -> TestClient:
    url = redis_url.rsplit("/", 1)[0] + f"/{DB}"
    return TestClient(create_app(Settings(redis_url=url, data_dir=tmp_path / "store", **settings)))


@pytest.fixture()
def client(redis, redis_url: str, tmp_path: Path) -> TestClient:
    return _client(redis_url, tmp_path)


def _submit(client: TestClient, headers=None) -> str:
    response = client.post(
        "/v1/jobs",
        data={"spec": json.dumps(SPEC)},
        files=capture_files({r: CAPTURE[r] for r in ("measurements", "patterns")}),
        headers=headers or {},
    )
    assert response.status_code == 202, response.text
    return response.json()["id"]


def _set_running(redis: Redis, job_id: str) -> None:
    redis.set(alive_key(job_id), 1, ex=60)  # as a worker's heartbeat does
    job = Job.fetch(job_id, connection=redis, serializer=JSONSerializer)
    job.set_status(RQStatus.STARTED)
    job.meta.update(stage="solve")
    job.save_meta()


def test_the_page_and_its_files_are_served_from_the_package(client: TestClient) -> None:
    page = client.get("/")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert "static/app.js" in page.text and "http" not in page.text.split("<body>")[0]
    policy = page.headers["content-security-policy"]
    assert "default-src 'self'" in policy and "frame-ancestors 'none'" in policy
    script = client.get("/static/app.js")
    assert script.status_code == 200 and "javascript" in script.headers["content-type"]
    assert "https://" not in script.text  # nothing fetched from a CDN
    missing = client.get("/static/nothing.js")
    assert missing.status_code == 404
    assert missing.headers["content-type"] == "application/problem+json"


def test_systems_lists_every_role_and_its_letters(client: TestClient) -> None:
    systems = client.get("/v1/systems").json()
    assert sorted(systems) == sorted(SYSTEMS)
    coded = systems["coded_exposure"]
    assert coded["required_roles"] == ["measurements", "mask"]
    assert "ground_truth" in coded["optional_roles"]
    assert coded["role_axes"]["measurements"] == ["KHW", "HW"]


def test_a_jobs_spec_comes_back_with_its_defaults(client: TestClient) -> None:
    job_id = _submit(client)
    spec = client.get(f"/v1/jobs/{job_id}/spec").json()
    assert spec["model"]["method"] == "ls"
    assert spec["recon"]["precision"] == "float32" and spec["recon"]["max_iter"] is None
    assert client.get("/v1/jobs/0123456789abcdef0123456789abcdef/spec").status_code == 404


def test_finish_asks_a_running_job_and_refuses_the_rest(client: TestClient, redis) -> None:
    job_id = _submit(client)
    queued = client.post(f"/v1/jobs/{job_id}/finish")
    assert queued.status_code == 409
    assert queued.json()["detail"] == (
        f"job {job_id} is queued and has no iterate yet; cancel it, or finish it once it runs."
    )
    assert not redis.exists(finish_key(job_id))
    _set_running(redis, job_id)
    asked = client.post(f"/v1/jobs/{job_id}/finish")
    assert asked.status_code == 202 and asked.json()["state"] == "RUNNING"
    assert redis.exists(finish_key(job_id))

    other = _submit(client)
    assert client.post(f"/v1/jobs/{other}/cancel").status_code == 202
    done = client.post(f"/v1/jobs/{other}/finish")
    assert done.status_code == 409
    assert done.json()["detail"] == f"job {other} is already CANCELED; nothing to finish."
    unknown = client.post("/v1/jobs/0123456789abcdef0123456789abcdef/finish")
    assert unknown.status_code == 404


def test_the_live_preview_is_served_while_it_exists(client: TestClient, redis) -> None:
    job_id = _submit(client)
    absent = client.get(f"/v1/jobs/{job_id}/live.png")
    assert absent.status_code == 404
    assert "has no live preview" in absent.json()["detail"]
    redis.set(live_preview_key(job_id), b"\x89PNG\r\n\x1a\nfake")
    shown = client.get(f"/v1/jobs/{job_id}/live.png")
    assert shown.status_code == 200 and shown.headers["content-type"] == "image/png"
    assert shown.content == b"\x89PNG\r\n\x1a\nfake"
    assert shown.headers["cache-control"] == "no-store"


def test_another_keys_job_cannot_be_finished_or_watched(
    redis, redis_url: str, tmp_path: Path
) -> None:
    keys = tmp_path / "keys"
    alice, bob = add_key(keys, "alice"), add_key(keys, "bob")
    client = _client(redis_url, tmp_path, api_keys_file=keys)
    job_id = _submit(client, {"Authorization": f"Bearer {alice}"})
    _set_running(redis, job_id)
    as_bob = {"Authorization": f"Bearer {bob}"}
    for method, path in [
        ("POST", f"/v1/jobs/{job_id}/finish"),
        ("GET", f"/v1/jobs/{job_id}/live.png"),
        ("GET", f"/v1/jobs/{job_id}/spec"),
    ]:
        response = client.request(method, path, headers=as_bob)
        assert response.status_code == 404, path
        assert response.json()["detail"] == f"there is no job {job_id!r}."
    assert not redis.exists(finish_key(job_id))
    assert client.get("/").status_code == 200  # the page itself needs no key
