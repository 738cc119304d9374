"""Workers recycle themselves after N jobs; `recon serve`'s supervisor replaces one that dies."""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

from recon_cli import serve
from tests.service.test_faults import SHORT_SPEC, _client, _fresh_db, _submit, _worker


def test_a_worker_exits_after_its_job_quota(redis_url: str, tmp_path: Path) -> None:
    url = _fresh_db(redis_url, 15)
    client = _client(url, tmp_path / "store")
    ids = [_submit(client, SHORT_SPEC) for _ in range(2)]
    worker = _worker(url, tmp_path / "store", tmp_path / "worker.log", "--max-jobs", "1")
    assert worker.wait(timeout=180) == 0  # not --burst: it left because of the quota
    states = sorted(client.get(f"/v1/jobs/{i}").json()["state"] for i in ids)
    assert states == ["COMPLETE", "QUEUED"]


def test_the_supervisor_replaces_a_dead_worker(monkeypatch) -> None:
    monkeypatch.setattr(
        serve, "WORKER_COMMAND", [sys.executable, "-c", "import time; time.sleep(120)"]
    )
    supervisor = serve.Supervisor(2, dict(os.environ))
    try:
        first = supervisor.workers[0]
        os.kill(first.pid, signal.SIGKILL)
        deadline = time.monotonic() + 10
        while supervisor.replaced == 0:
            assert time.monotonic() < deadline
            time.sleep(0.1)
        assert supervisor.workers[0].pid != first.pid
        assert all(w.poll() is None for w in supervisor.workers)
    finally:
        supervisor.stop()
    assert all(w.poll() is not None for w in supervisor.workers)


def test_a_worker_refuses_a_heartbeat_ttl_that_is_not_whole_seconds(
    redis_url: str, tmp_path: Path
) -> None:
    log = tmp_path / "worker.log"
    worker = _worker(redis_url, tmp_path / "store", log, RECON_WORKER_ALIVE_TTL_S="0.5")
    assert worker.wait(timeout=60) == 1
    assert "RECON_WORKER_ALIVE_TTL_S must be a whole number of seconds >= 1, not '0.5'" in (
        log.read_text()
    )
