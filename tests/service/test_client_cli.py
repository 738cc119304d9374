"""The scripting client: `recon submit`, `status`, `wait`, `fetch` against the running service."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from scenes import simulate_coded_exposure
from tests.conftest import REPO, RunningService


def _recon(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "recon_cli.main", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_submit_wait_fetch(service: RunningService, tmp_path: Path) -> None:
    capture = simulate_coded_exposure(snapshots=1, frames_per_snapshot=4, height=24, width=24)
    inputs = []
    for role in ("measurements", "mask"):
        np.save(tmp_path / f"{role}.npy", capture[role])
        inputs += ["--input", f"{role}={tmp_path / f'{role}.npy'}"]
    (tmp_path / "spec.json").write_text(
        json.dumps({"model": {"system": "coded_exposure"}, "outputs": ["npy"]})
    )

    submitted = _recon("submit", "--url", service.url, str(tmp_path / "spec.json"), *inputs)
    assert submitted.returncode == 0, submitted.stderr
    job_id = json.loads(submitted.stdout)["id"]

    waited = _recon("wait", "--url", service.url, job_id)
    assert waited.returncode == 0, waited.stdout + waited.stderr
    assert json.loads(waited.stdout)["state"] == "COMPLETE"

    status = json.loads(_recon("status", "--url", service.url, job_id).stdout)
    assert status["outputs"] == ["report.json", "result.npy"]  # only what the spec asked for

    fetched = _recon("fetch", "--url", service.url, job_id, "--out", str(tmp_path / "got"))
    assert fetched.returncode == 0, fetched.stderr
    assert np.load(tmp_path / "got" / "result.npy").shape == (4, 24, 24)
    assert json.loads((tmp_path / "got" / "report.json").read_text())["system"] == "coded_exposure"


def test_batch_wait_reprocess_and_report(service: RunningService, tmp_path: Path) -> None:
    from scenes import simulate_structured_light

    capture = simulate_structured_light(depth=16, height=8, width=8, patterns=8)
    inputs = []
    for role in ("measurements", "patterns", "ground_truth"):
        np.save(tmp_path / f"{role}.npy", capture[role])
        inputs += ["--input", f"{role}={tmp_path / f'{role}.npy'}"]
    spec = {"model": {"system": "structured_light", "method": "ls"}, "outputs": ["npy"]}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    for _ in range(2):
        done = _recon(
            "submit", "--url", service.url, str(tmp_path / "spec.json"), *inputs, "--tag", "batch-1"
        )
        assert done.returncode == 0, done.stderr
    waited = _recon("wait", "--url", service.url, "--tag", "batch-1")
    assert waited.returncode == 0, waited.stderr
    assert "100.0%" in waited.stderr and "(2 COMPLETE)" in waited.stderr  # the progress bar

    spec["model"]["method"] = "cs_both"
    (tmp_path / "v2.json").write_text(json.dumps(spec))
    again = _recon(
        "reprocess",
        "--url",
        service.url,
        str(tmp_path / "v2.json"),
        "--tag",
        "batch-1",
        "--new-tag",
        "batch-1-v2",
    )
    assert again.returncode == 0, again.stderr
    assert len(again.stdout.splitlines()) == 2
    assert _recon("wait", "--url", service.url, "--tag", "batch-1-v2").returncode == 0

    table = _recon("report", "--url", service.url, "--tag", "batch-1-v2", "--format", "csv")
    assert table.returncode == 0, table.stderr
    import csv
    import io

    rows = list(csv.DictReader(io.StringIO(table.stdout)))
    assert len(rows) == 2 and {r["state"] for r in rows} == {"COMPLETE"}
    assert all(float(r["nrmse"]) < 0.5 and int(r["iterations"]) > 1 for r in rows)
    markdown = _recon("report", "--url", service.url, "--tag", "batch-1")
    assert markdown.stdout.startswith("| id | system | state |")
    assert len(markdown.stdout.splitlines()) == 4  # header, rule, two jobs
    where = _recon(
        "report", "--url", service.url, "--tag", "batch-1-v2", "--format", "csv", "--provenance"
    )
    sources = list(csv.DictReader(io.StringIO(where.stdout)))
    from workers.provenance import git_commit

    assert [r["git_commit"] for r in sources] == [git_commit()[:12]] * 2
    assert all(r["device"].startswith("cpu") and r["jax"] for r in sources)
    assert all("measurements=" in r["inputs_sha256"] for r in sources)


def test_a_lab_mat_file_through_submit_and_reprocess(
    service: RunningService, tmp_path: Path
) -> None:
    """`recon submit --input ROLE=PATH:KEY --axes ROLE=LETTERS`: the service reads the lab's
    (H, W, T) arrays by key, stores them canonical; a reprocess inherits the layout."""
    from scipy.io import savemat

    capture = simulate_coded_exposure(snapshots=1, frames_per_snapshot=4, height=24, width=24)
    mat = tmp_path / "lab.mat"
    savemat(
        mat,
        {
            k: np.moveaxis(capture[r], 0, -1)
            for k, r in [("meas", "measurements"), ("mask", "mask")]
        },
    )
    spec = {"model": {"system": "coded_exposure"}, "recon": {"prior": "tv"}, "outputs": ["npy"]}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    submitted = _recon(
        "submit", "--url", service.url, str(tmp_path / "spec.json"),
        "--input", f"measurements={mat}:meas", "--axes", "measurements=HWK",
        "--input", f"mask={mat}:mask", "--axes", "mask=HWT",
    )  # fmt: skip
    assert submitted.returncode == 0, submitted.stderr
    job_id = json.loads(submitted.stdout)["id"]
    assert _recon("wait", "--url", service.url, job_id).returncode == 0
    stored = service.data_dir / "jobs" / job_id / "inputs"
    np.testing.assert_array_equal(np.load(stored / "mask.npy"), capture["mask"])
    with service.client() as client:
        assert client.get(f"/v1/jobs/{job_id}").json()["state"] == "COMPLETE"
        again = client.post(f"/v1/jobs/{job_id}/reprocess", json={"spec": spec})
        assert again.status_code == 202, again.text
        other = {**spec, "inputs": {"mask": {"axes": "THW"}}}
        refused = client.post(f"/v1/jobs/{job_id}/reprocess", json={"spec": other})
    assert refused.status_code == 422
    assert refused.json()["detail"].startswith(f"spec.inputs differs from job {job_id}'s;")
    assert _recon("wait", "--url", service.url, again.json()["id"]).returncode == 0
    second = json.loads((service.data_dir / "jobs" / again.json()["id"] / "spec.json").read_text())
    assert second["inputs"]["mask"] == {"key": "mask", "axes": "HWT"}


def test_a_colour_capture_end_to_end_gives_a_colour_preview(
    service: RunningService, tmp_path: Path
) -> None:
    """A Bayer mosaic through `recon submit`, `wait`, `fetch`: RGB result, RGB TIFF pages and a
    colour preview.png come back."""
    import OpenImageIO as oiio

    from scenes.colour import colour_video, mosaic_capture

    capture = mosaic_capture(colour_video(2, 4, 32) * 255, "GRBG", 2)
    inputs = []
    for role in ("measurements", "mask"):
        np.save(tmp_path / f"{role}.npy", capture[role])
        inputs += ["--input", f"{role}={tmp_path / f'{role}.npy'}"]
    (tmp_path / "spec.json").write_text(
        json.dumps({"model": {"system": "coded_exposure", "bayer": "GRBG"}})
    )
    submitted = _recon("submit", "--url", service.url, str(tmp_path / "spec.json"), *inputs)
    assert submitted.returncode == 0, submitted.stderr
    job_id = json.loads(submitted.stdout)["id"]
    assert _recon("wait", "--url", service.url, job_id).returncode == 0
    fetched = _recon("fetch", "--url", service.url, job_id, "--out", str(tmp_path / "out"))
    assert fetched.returncode == 0, fetched.stderr
    assert np.load(tmp_path / "out" / "result.npy").shape == (4, 32, 32, 3)
    preview = oiio.ImageInput.open(str(tmp_path / "out" / "preview.png"))
    assert preview.spec().nchannels == 3
    pixels = preview.read_image()
    preview.close()
    assert np.ptp(pixels[..., 0] - pixels[..., 2]) > 0.05  # the colours differ: not grey
    tif = oiio.ImageInput.open(str(tmp_path / "out" / "result.tif"))
    assert tif.spec().nchannels == 3 and tif.spec().height == 32
    tif.close()


def test_finish_stops_a_running_job_and_keeps_its_iterate(
    service: RunningService, tmp_path: Path
) -> None:
    import time

    capture = simulate_coded_exposure(snapshots=1, frames_per_snapshot=4, height=24, width=24)
    inputs = []
    for role in ("measurements", "mask"):
        np.save(tmp_path / f"{role}.npy", capture[role])
        inputs += ["--input", f"{role}={tmp_path / f'{role}.npy'}"]
    spec = {"model": {"system": "coded_exposure"}, "recon": {"prior": "tv", "max_iter": 100000}}
    (tmp_path / "spec.json").write_text(json.dumps(spec))
    submitted = _recon("submit", "--url", service.url, str(tmp_path / "spec.json"), *inputs)
    job_id = json.loads(submitted.stdout)["id"]
    try:
        deadline = time.monotonic() + 120
        while json.loads(_recon("status", "--url", service.url, job_id).stdout)["state"] in (
            "QUEUED",
            "INITIALIZING",
        ):
            assert time.monotonic() < deadline, "the job never started"
            time.sleep(0.5)
        finished = _recon("finish", "--url", service.url, job_id)
        assert finished.returncode == 0, finished.stderr
        waited = _recon("wait", "--url", service.url, job_id)
        assert json.loads(waited.stdout)["state"] == "COMPLETE"
    finally:
        _recon("cancel", "--url", service.url, job_id)
    fetched = _recon("fetch", "--url", service.url, job_id, "--out", str(tmp_path / "got"))
    assert fetched.returncode == 0, fetched.stderr
    report = json.loads((tmp_path / "got" / "report.json").read_text())
    assert report["finished_early"] and report["solver"]["iterations"] < 100000
    again = _recon("finish", "--url", service.url, job_id)
    assert again.returncode != 0
    assert "is already COMPLETE; nothing to finish." in again.stderr + again.stdout
