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
