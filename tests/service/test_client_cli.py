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
