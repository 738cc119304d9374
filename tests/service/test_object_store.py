"""The artifact store on S3-compatible object storage (a local moto server): the API and a
worker on separate local caches share nothing but REDIS_URL and the store's URL."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np
import pytest
from fastapi.testclient import TestClient

from jobqueue.embedded import free_port
from service.app import create_app
from service.settings import Settings
from tests.service.test_faults import CAPTURE, SHORT_SPEC, _files, _fresh_db, _until, _worker

moto_server = pytest.importorskip("moto.server")
s3fs = pytest.importorskip("s3fs")


@pytest.fixture
def s3(tmp_path: Path):
    port = free_port()
    server = moto_server.ThreadedMotoServer(ip_address="127.0.0.1", port=port, verbose=False)
    server.start()
    options = {
        "key": "test",
        "secret": "test",
        "client_kwargs": {"endpoint_url": f"http://127.0.0.1:{port}", "region_name": "us-east-1"},
    }
    import boto3

    boto3.client(
        "s3",
        endpoint_url=f"http://127.0.0.1:{port}",
        aws_access_key_id="test",
        aws_secret_access_key="test",
        region_name="us-east-1",
    ).create_bucket(Bucket="recon-artifacts")
    try:
        yield "s3://recon-artifacts/lab", options
    finally:
        server.stop()


def test_a_worker_elsewhere_needs_only_redis_and_the_store_url(
    redis_url: str, tmp_path: Path, s3, monkeypatch
) -> None:
    url, options = s3
    redis = _fresh_db(redis_url, 11)
    settings = Settings(
        redis_url=redis, data_dir=tmp_path / "api-cache", store_url=url, store_options=options
    )
    client = TestClient(create_app(settings))
    # the worker: another machine's disk, the store by URL only
    monkeypatch.setenv("RECON_STORE_URL", url)
    monkeypatch.setenv("RECON_STORE_OPTIONS", json.dumps(options))
    worker = _worker(redis, tmp_path / "worker-cache", tmp_path / "worker.log")
    try:
        response = client.post("/v1/jobs", data={"spec": json.dumps(SHORT_SPEC)}, files=_files())
        assert response.status_code == 202, response.text
        job_id = response.json()["id"]
        status = _until(client, job_id, {"COMPLETE", "EXECUTOR_ERROR", "SYSTEM_ERROR"})
        assert status["state"] == "COMPLETE", (status, (tmp_path / "worker.log").read_text())
        assert status["outputs"] == ["report.json", "result.npy"]
        raw = client.get(f"/v1/jobs/{job_id}/outputs/result.npy").content
    finally:
        worker.kill()
        worker.wait()
    assert np.load(io.BytesIO(raw)).shape == CAPTURE["ground_truth"].shape
    fs = s3fs.S3FileSystem(**options)
    stored = sorted(p.rsplit("/", 1)[-1] for p in fs.find(f"recon-artifacts/lab/jobs/{job_id}"))
    assert stored == [
        "final.json",
        "ground_truth.npy",
        "measurements.npy",
        "patterns.npy",
        "record.json",
        "report.json",
        "result.npy",
        "spec.json",
    ]
    # the API's own disk holds no job (only what it cached to serve the download)
    assert not (tmp_path / "api-cache" / "jobs" / job_id / "inputs").exists()


def test_a_listing_sees_what_another_machine_wrote_since(s3, tmp_path: Path) -> None:
    from api_schemas import parse_spec
    from recon_io.remote_store import RemoteJobStore

    url, options = s3
    api = RemoteJobStore(url, tmp_path / "api", options)
    # another machine: its own filesystem object, not fsspec's shared instance
    worker = RemoteJobStore(url, tmp_path / "worker", {**options, "skip_instance_cache": True})
    job_id = api.new_id()
    api.save_job(job_id, parse_spec(json.dumps(SHORT_SPEC)), {"measurements": np.ones(3)}, {})
    assert api.list_outputs(job_id) == [] and job_id in api.job_ids()
    out = worker.outputs_dir(job_id)
    out.mkdir(parents=True)
    (out / "result.npy").write_bytes(b"x")
    worker.publish_outputs(job_id)
    assert api.list_outputs(job_id) == ["result.npy"]  # not the listing cached a moment ago
    (out / "report.json").write_text("{}")
    worker.publish_outputs(job_id)
    assert api.list_outputs(job_id) == ["report.json", "result.npy"]
    assert api.output_file(job_id, "report.json").read_text() == "{}"
    assert worker.input_paths(job_id)["measurements"].is_file()
