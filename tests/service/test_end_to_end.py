"""Through the HTTP API, a real Redis and a real worker process: submit, poll, download."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from redis import Redis
from rq.job import Job
from rq.serializers import JSONSerializer

from jobqueue import job_queue
from scenes import simulate_coded_exposure
from tests.conftest import RunningService
from tests.service.uploads import capture_files as _files
from tests.service.uploads import wait_for_job as _wait

SPEC = {"model": {"system": "coded_exposure"}, "recon": {"data_scale": 255.0}}


@pytest.fixture(scope="module")
def capture() -> dict[str, np.ndarray]:
    return simulate_coded_exposure(snapshots=2, frames_per_snapshot=8, height=48, width=48, seed=2)


@pytest.fixture(scope="module")
def completed(service: RunningService, capture) -> dict:
    with service.client() as client:
        response = client.post("/v1/jobs", data={"spec": json.dumps(SPEC)}, files=_files(capture))
        assert response.status_code == 202, response.text
        status = _wait(client, response.json()["id"])
    return {"submit": response, "status": status}


def test_submit_answers_202_with_location(completed) -> None:
    response = completed["submit"]
    body = response.json()
    assert response.headers["location"] == f"/v1/jobs/{body['id']}"
    assert body["state"] == "QUEUED" and body["system"] == "coded_exposure"
    assert body["progress"] == 0.0


def test_job_completes_with_outputs_and_timings(completed) -> None:
    status = completed["status"]
    assert status["state"] == "COMPLETE", status
    assert status["progress"] == 1.0
    assert status["outputs"] == [
        "preview.gif",
        "preview.png",
        "report.json",
        "result.npy",
        "result.tif",
    ]
    assert set(status["timings_s"]) >= {"load", "compile", "solve", "write", "total"}
    parts = sum(v for k, v in status["timings_s"].items() if k != "total")
    assert parts == pytest.approx(status["timings_s"]["total"], rel=0.05)
    assert status["error"] is None


def test_downloaded_result_matches_the_report(service: RunningService, completed, capture) -> None:
    job_id = completed["status"]["id"]
    with service.client() as client:
        report = client.get(f"/v1/jobs/{job_id}/outputs/report.json").json()
        raw = client.get(f"/v1/jobs/{job_id}/outputs/result.npy")
    assert raw.status_code == 200
    result = np.load(io.BytesIO(raw.content))
    assert result.dtype == np.float32 and result.shape == (16, 48, 48)
    truth = capture["ground_truth"]
    psnr = np.mean(
        [
            10 * np.log10(truth.max() ** 2 / np.mean((r - t) ** 2))
            for r, t in zip(result, truth, strict=True)
        ]
    )
    assert report["metrics"]["psnr"] == pytest.approx(psnr, abs=1e-3)
    assert report["metrics"]["psnr"] > 24.0
    for key in (
        "system",
        "result_shape",
        "model",
        "solver",
        "residual",
        "timings_s",
        "peak_memory_mb",
    ):
        assert key in report
    assert set(report["solver"]) >= {"name", "iterations", "stop_reason"}
    assert set(report["timings_s"]) >= {"load", "compile", "solve", "write", "total"}
    assert report["solver"]["residual_history"][-1] == pytest.approx(report["residual"], rel=0.5)


def test_range_requests_get_206(service: RunningService, completed) -> None:
    job_id = completed["status"]["id"]
    with service.client() as client:
        whole = client.get(f"/v1/jobs/{job_id}/outputs/result.tif").content
        part = client.get(f"/v1/jobs/{job_id}/outputs/result.tif", headers={"Range": "bytes=10-99"})
    assert part.status_code == 206
    assert part.content == whole[10:100]
    assert part.headers["content-range"] == f"bytes 10-99/{len(whole)}"


def test_the_job_ran_in_the_worker_process_itself(service: RunningService, completed) -> None:
    """No fork: the job's meta carries the pid of the worker process the suite started."""
    job = Job.fetch(
        completed["status"]["id"],
        connection=Redis.from_url(service.redis_url),
        serializer=JSONSerializer,
    )
    assert job.meta["worker_pid"] == service.worker.pid


def test_unknown_job_and_output_are_404_problems(service: RunningService, completed) -> None:
    job_id = completed["status"]["id"]
    with service.client() as client:
        missing_job = client.get("/v1/jobs/" + "0" * 32)
        missing_output = client.get(f"/v1/jobs/{job_id}/outputs/secret.txt")
        traversal = client.get(f"/v1/jobs/{job_id}/outputs/..%2Fspec.json")
    for response in (missing_job, missing_output, traversal):
        assert response.status_code == 404
        assert response.headers["content-type"] == "application/problem+json"
        assert response.json()["status"] == 404
    assert missing_job.json()["detail"] == f"there is no job {'0' * 32!r}."
    assert missing_output.json()["detail"].startswith(f"job {job_id} has no output 'secret.txt'")


def test_schema_is_served(service: RunningService) -> None:
    with service.client() as client:
        schema = client.get("/v1/schema").json()
    assert set(schema["properties"]) == {"model", "inputs", "recon", "outputs"}
    assert "coded_exposure" in json.dumps(schema)


def test_a_failing_job_ends_executor_error(service: RunningService, capture) -> None:
    """Inputs that pass upload checks but fail in the engine end EXECUTOR_ERROR with a reason.
    Stored directly (as a reprocess of damaged inputs would be) to reach the worker."""
    from recon_io.store import JobStore

    store = JobStore(service.data_dir)
    job_id = store.new_id()
    bad = {**capture, "mask": capture["mask"][:, :10]}
    from api_schemas import parse_spec

    store.save_job(job_id, parse_spec(SPEC), bad)
    queue = job_queue(Redis.from_url(service.redis_url))
    queue.enqueue_call(
        "workers.jobs.run_job",
        args=[job_id],
        job_id=job_id,
        meta={"system": "coded_exposure", "created_at": "now"},
    )
    with service.client() as client:
        status = _wait(client, job_id)
    assert status["state"] == "EXECUTOR_ERROR"
    assert status["error"]["title"] == "Invalid input"
    assert "same (H, W)" in status["error"]["detail"]


def test_staging_is_emptied_after_uploads(service: RunningService, completed) -> None:
    assert not any(Path(service.data_dir, "staging").iterdir())


def test_flexible_voxels_job_serves_its_interpretation_map(service: RunningService) -> None:
    from scenes import simulate_flexible_voxels

    capture = simulate_flexible_voxels(frames=2, block=2, height=32, width=32, speed_px=0.5)
    spec = {"model": {"system": "flexible_voxels", "block": 2}, "outputs": ["npy"]}
    with service.client() as client:
        response = client.post("/v1/jobs", data={"spec": json.dumps(spec)}, files=_files(capture))
        assert response.status_code == 202, response.text
        status = _wait(client, response.json()["id"])
        assert status["state"] == "COMPLETE", status
        assert "interpretation_map.npy" in status["outputs"]
        raw = client.get(f"/v1/jobs/{status['id']}/outputs/interpretation_map.npy")
    choice = np.load(io.BytesIO(raw.content))
    assert choice.shape == (2, 32, 32) and set(np.unique(choice)) <= {1, 2, 4}


def test_structured_light_job_returns_the_volume(service: RunningService) -> None:
    from scenes import simulate_structured_light

    capture = simulate_structured_light(depth=16, height=8, width=8, patterns=8)
    spec = {"model": {"system": "structured_light", "method": "auto"}, "outputs": ["npy"]}
    with service.client() as client:
        response = client.post("/v1/jobs", data={"spec": json.dumps(spec)}, files=_files(capture))
        assert response.status_code == 202, response.text
        status = _wait(client, response.json()["id"])
        assert status["state"] == "COMPLETE", status
        volume = np.load(
            io.BytesIO(client.get(f"/v1/jobs/{status['id']}/outputs/result.npy").content)
        )
        report = client.get(f"/v1/jobs/{status['id']}/outputs/report.json").json()
    assert volume.shape == (16, 8, 8)
    assert report["model"]["method"] in ("ls", "nnls", "cs_value", "cs_gradient", "cs_both")
    assert report["metrics"]["nrmse"] < 0.5


def test_the_report_says_where_the_result_came_from(
    service: RunningService, completed, capture
) -> None:
    import hashlib
    import socket

    from tests.service.uploads import npy_bytes
    from workers.provenance import git_commit

    job_id = completed["status"]["id"]
    with service.client() as client:
        provenance = client.get(f"/v1/jobs/{job_id}/outputs/report.json").json()["provenance"]
        again = client.post(f"/v1/jobs/{job_id}/reprocess", json={"spec": SPEC}).json()
        assert _wait(client, again["id"])["state"] == "COMPLETE"
        reprocessed = client.get(f"/v1/jobs/{again['id']}/outputs/report.json").json()
    uploaded = {role: hashlib.sha256(npy_bytes(a)).hexdigest() for role, a in capture.items()}
    assert provenance["inputs_sha256"] == uploaded  # the bytes as sent, not as stored
    assert reprocessed["provenance"]["inputs_sha256"] == uploaded  # the parent's inputs
    assert provenance["spec"]["recon"]["quality"] == "auto"  # defaults filled in
    assert provenance["spec"]["recon"]["data_scale"] == 255.0
    versions = provenance["versions"]
    assert versions["recon"] and versions["jax"] and versions["numpy"] == np.__version__
    assert provenance["git_commit"] == git_commit() and len(provenance["git_commit"]) == 40
    assert provenance["device"].startswith("cpu")
    assert provenance["host"] == socket.gethostname()


def test_the_job_index_follows_the_worker(service: RunningService, completed) -> None:
    from jobqueue.job_index import STATE_OF, JobIndex

    job_id = completed["status"]["id"]
    redis = Redis.from_url(service.redis_url)
    assert JobIndex(redis).ready()  # built by the API on start
    assert redis.hget(STATE_OF, job_id) == b"COMPLETE"  # moved there by the worker
    with service.client() as client:
        listed = client.get("/v1/jobs", params={"state": "COMPLETE", "limit": 200}).json()
        queued = client.get("/v1/jobs", params={"state": "QUEUED", "limit": 200}).json()
    assert job_id in [j["id"] for j in listed["jobs"]]
    assert job_id not in [j["id"] for j in queued["jobs"]]
