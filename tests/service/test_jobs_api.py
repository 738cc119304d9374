"""Listing, tags, idempotency, API keys, rate limits and the spec cap, against the app in this
process on its own Redis database (no worker serves it, so jobs stay QUEUED)."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from recon_io.store import JobStore
from scenes import simulate_structured_light
from service.app import create_app
from service.auth import add_key
from service.settings import Settings

CAPTURE = simulate_structured_light(depth=8, height=4, width=4, patterns=4)
SPEC = {"model": {"system": "structured_light", "method": "ls"}}


def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def _files(names: dict[str, str] | None = None) -> list:
    names = names or {}
    return [
        (role, (names.get(role, f"{role}.npy"), _npy(CAPTURE[role]), "application/octet-stream"))
        for role in ("measurements", "patterns")
    ]


def _app(redis_url: str, tmp_path: Path, db: int, **settings) -> TestClient:
    base = redis_url.rsplit("/", 1)[0]
    from redis import Redis

    Redis.from_url(f"{base}/{db}").flushdb()
    app = create_app(Settings(redis_url=f"{base}/{db}", data_dir=tmp_path / "store", **settings))
    return TestClient(app)


def _submit(client: TestClient, spec=SPEC, tags=None, headers=None, names=None):
    data = {"spec": json.dumps(spec)}
    if tags is not None:
        data["tags"] = json.dumps(tags)
    return client.post("/v1/jobs", data=data, files=_files(names), headers=headers or {})


def test_jobs_are_listed_newest_first_filtered_and_paged(redis_url: str, tmp_path: Path) -> None:
    client = _app(redis_url, tmp_path, 3)
    ids = []
    for i in range(5):
        response = _submit(client, tags=["run-a"] if i % 2 == 0 else ["run-b", "x"])
        assert response.status_code == 202, response.text
        assert response.json()["tags"] == (["run-a"] if i % 2 == 0 else ["run-b", "x"])
        ids.append(response.json()["id"])
    page = client.get("/v1/jobs", params={"limit": 2}).json()
    assert [j["id"] for j in page["jobs"]] == ids[::-1][:2]
    seen = [j["id"] for j in page["jobs"]]
    while page["next_page_token"]:
        page = client.get(
            "/v1/jobs", params={"limit": 2, "page_token": page["next_page_token"]}
        ).json()
        seen += [j["id"] for j in page["jobs"]]
    assert seen == ids[::-1]
    tagged = client.get("/v1/jobs", params={"tag": "run-a"}).json()["jobs"]
    assert [j["id"] for j in tagged] == [ids[4], ids[2], ids[0]]
    assert client.get("/v1/jobs", params={"state": "COMPLETE"}).json()["jobs"] == []
    assert len(client.get("/v1/jobs", params={"state": "QUEUED"}).json()["jobs"]) == 5
    assert client.get("/v1/jobs", params={"system": "cs_lds"}).json()["jobs"] == []
    bad = client.get("/v1/jobs", params={"page_token": "not-a-token"})
    assert bad.status_code == 422
    assert bad.json()["detail"] == (
        "page_token is not one this service gave out; start again without it."
    )
    bad_tag = _submit(client, tags=["no spaces"])
    assert bad_tag.status_code == 422
    assert bad_tag.json()["detail"] == (
        "tag 'no spaces' is not allowed; a tag is 1-64 letters, digits or _ . : -."
    )


def test_idempotency_key_returns_the_first_job(redis_url: str, tmp_path: Path) -> None:
    client = _app(redis_url, tmp_path, 4)
    first = _submit(client, headers={"Idempotency-Key": "capture-17"})
    again = _submit(client, headers={"Idempotency-Key": "capture-17"})
    assert first.status_code == 202 and again.status_code == 200
    assert again.json()["id"] == first.json()["id"]
    assert again.headers["Idempotent-Replayed"] == "true"
    assert len(client.get("/v1/jobs").json()["jobs"]) == 1
    other = _submit(
        client,
        spec={"model": {"system": "structured_light", "method": "nnls"}},
        headers={"Idempotency-Key": "capture-17"},
    )
    assert other.status_code == 422
    assert other.json()["detail"] == (
        "this Idempotency-Key was used with a different request (spec, tags or inputs); use a "
        "new key for a new job."
    )


def test_api_keys_own_their_jobs(redis_url: str, tmp_path: Path) -> None:
    keys_file = tmp_path / "keys"
    alice, bob = add_key(keys_file, "alice"), add_key(keys_file, "bob")
    assert alice not in keys_file.read_text()  # only hashes are stored
    client = _app(redis_url, tmp_path, 5, api_keys_file=keys_file)
    missing = _submit(client)
    assert missing.status_code == 401
    assert missing.headers["WWW-Authenticate"] == "Bearer"
    assert missing.json()["detail"] == (
        "this service needs an API key: send 'Authorization: Bearer <key>'."
    )
    wrong = client.get("/v1/jobs", headers={"Authorization": "Bearer nope"})
    assert wrong.status_code == 401 and wrong.json()["detail"] == "the API key is not valid."
    as_alice = {"Authorization": f"Bearer {alice}"}
    as_bob = {"Authorization": f"Bearer {bob}"}
    job_id = _submit(client, headers=as_alice).json()["id"]
    assert client.get(f"/v1/jobs/{job_id}", headers=as_alice).status_code == 200
    for method, path in [
        ("GET", f"/v1/jobs/{job_id}"),
        ("GET", f"/v1/jobs/{job_id}/outputs/report.json"),
        ("POST", f"/v1/jobs/{job_id}/cancel"),
    ]:
        response = client.request(method, path, headers=as_bob)
        assert response.status_code == 404, path
        assert response.json()["detail"] == f"there is no job {job_id!r}."
    reprocess = client.post(f"/v1/jobs/{job_id}/reprocess", json={"spec": SPEC}, headers=as_bob)
    assert reprocess.status_code == 404
    assert client.get("/v1/jobs", headers=as_bob).json()["jobs"] == []
    assert len(client.get("/v1/jobs", headers=as_alice).json()["jobs"]) == 1
    assert client.get("/v1/healthz").status_code == 200  # health needs no key


def test_rate_limit_answers_429_with_retry_after(redis_url: str, tmp_path: Path) -> None:
    client = _app(redis_url, tmp_path, 6, rate_limit_per_minute=3)
    # 8 quick requests span at most two one-minute windows, so one window sees 4 or more
    responses = [client.get("/v1/jobs") for _ in range(8)]
    assert responses[0].status_code == 200
    limited = next(r for r in responses if r.status_code == 429)
    assert {r.status_code for r in responses} == {200, 429}
    assert 1 <= int(limited.headers["Retry-After"]) <= 60
    assert limited.json()["detail"].startswith("more than 3 requests in a minute from this key")


def test_spec_over_the_cap_is_413(redis_url: str, tmp_path: Path) -> None:
    client = _app(redis_url, tmp_path, 7, max_spec_bytes=100)
    spec = {"model": {"system": "structured_light", "method": "ls"}, "outputs": ["npy"] * 30}
    response = _submit(client, spec=spec)
    assert response.status_code == 413
    assert response.json()["detail"] == "the spec is over the limit of 100 bytes."


def test_client_filenames_never_reach_the_disk(redis_url: str, tmp_path: Path) -> None:
    client = _app(redis_url, tmp_path, 8)
    names = {"measurements": "../../escape.npy", "patterns": "/etc/passwd"}
    response = _submit(client, names=names)
    assert response.status_code == 202, response.text
    job_dir = tmp_path / "store" / "jobs" / response.json()["id"]
    stored = sorted(p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*") if p.is_file())
    assert not (tmp_path / "escape.npy").exists()
    assert sorted(p.name for p in (job_dir / "inputs").iterdir()) == [
        "measurements.npy",
        "patterns.npy",
    ]
    assert all(".." not in s and "passwd" not in s for s in stored)


def test_cancel_of_a_queued_job_means_it_never_starts(redis_url: str, tmp_path: Path) -> None:
    client = _app(redis_url, tmp_path, 9)
    job_id = _submit(client).json()["id"]
    response = client.post(f"/v1/jobs/{job_id}/cancel")
    assert response.status_code == 202
    assert response.json()["state"] == "CANCELED"
    from redis import Redis
    from rq import Queue

    base = redis_url.rsplit("/", 1)[0]
    assert job_id not in Queue("recon", connection=Redis.from_url(f"{base}/9")).job_ids
    again = client.post(f"/v1/jobs/{job_id}/cancel")
    assert again.status_code == 409
    assert again.json()["detail"] == f"job {job_id} is already CANCELED; nothing to cancel."


def test_a_restarted_service_requeues_what_redis_lost(redis_url: str, tmp_path: Path) -> None:
    client = _app(redis_url, tmp_path, 10)
    job_id = _submit(client).json()["id"]
    from redis import Redis

    base = redis_url.rsplit("/", 1)[0]
    Redis.from_url(f"{base}/10").flushdb()  # Redis lost everything; the store did not
    restarted = create_app(Settings(redis_url=f"{base}/10", data_dir=tmp_path / "store"))
    assert restarted.state.requeued_at_start == 1
    status = TestClient(restarted).get(f"/v1/jobs/{job_id}").json()
    assert status["state"] == "QUEUED"
    assert JobStore(tmp_path / "store").load_record(job_id)["owner"] == "anonymous"


@pytest.mark.parametrize(
    ("body", "detail"),
    [
        ({"tags": []}, 'the body needs a "spec": the new job spec.'),
        (
            {"spec": {"model": {"system": "structured_light", "method": "ls"}, "recon": {"x": 1}}},
            None,
        ),
    ],
)
def test_reprocess_refuses_a_bad_body(redis_url: str, tmp_path: Path, body, detail) -> None:
    client = _app(redis_url, tmp_path, 11)
    job_id = _submit(client).json()["id"]
    response = client.post(f"/v1/jobs/{job_id}/reprocess", json=body)
    assert response.status_code == 422
    if detail is not None:
        assert response.json()["detail"] == detail


def test_a_gpu_job_is_refused_where_no_worker_has_a_gpu(redis_url: str, tmp_path: Path) -> None:
    client = _app(redis_url, tmp_path, 12)
    spec = {**SPEC, "recon": {"device": "gpu"}}
    response = _submit(client, spec=spec)
    assert response.status_code == 422
    assert response.json()["detail"] == (
        "recon.device is 'gpu' but no worker with a GPU serves this deployment; leave "
        "recon.device out (or 'any') to run on a CPU worker."
    )
    from redis import Redis
    from rq import Worker

    from jobqueue.connection import GPU_QUEUE_NAME, job_queue

    base = redis_url.rsplit("/", 1)[0]
    connection = Redis.from_url(f"{base}/12")
    gpu_worker = Worker([job_queue(connection, GPU_QUEUE_NAME)], connection=connection)
    gpu_worker.register_birth()  # a GPU worker announces itself
    try:
        accepted = _submit(client, spec=spec)
        assert accepted.status_code == 202
        assert accepted.json()["id"] in job_queue(connection, GPU_QUEUE_NAME).job_ids
        assert accepted.json()["id"] not in job_queue(connection).job_ids
    finally:
        gpu_worker.register_death()


def test_a_full_store_refuses_with_507_and_keeps_nothing(redis_url: str, tmp_path: Path) -> None:
    client = _app(redis_url, tmp_path, 1, min_free_bytes=1 << 62)
    response = _submit(client)
    assert response.status_code == 507
    assert response.json()["title"] == "Insufficient storage"
    assert (
        "MiB free, under the 4398046511104 MiB it keeps in reserve; nothing was stored."
        in (response.json()["detail"])
    )
    store = tmp_path / "store"
    assert list((store / "jobs").iterdir()) == [] and list((store / "staging").iterdir()) == []
