"""Shared fixtures. The suite starts its own redis-server on a free port and stops it after;
it never touches a Redis the machine may already run."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

from jobqueue.embedded import EmbeddedRedis, free_port
from recon_cli.serve import api_command

REPO = Path(__file__).resolve().parents[1]


def pytest_configure(config: pytest.Config) -> None:
    """One persistent compile cache for the whole run: both xdist workers (spawned after this
    with this environment) and the service and CLI processes the tests start. Set here, before
    any test module is imported: several call engine.runtime.configure() at import, which
    once fixed the cache at ~/.cache/recon/jax before a session fixture could point it
    elsewhere (a run wrote 7707 entries into the user's home). Shared, a kernel one worker
    compiled is read by the other; JAX recompiles an entry it cannot read."""
    if "PYTEST_XDIST_WORKER" in os.environ or "RECON_JAX_CACHE_DIR" in os.environ:
        return
    cache = tempfile.mkdtemp(prefix="recon-test-jax-cache-")
    os.environ["RECON_JAX_CACHE_DIR"] = cache
    config.add_cleanup(lambda: shutil.rmtree(cache, ignore_errors=True))


@pytest.fixture(scope="session")
def redis_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    with EmbeddedRedis(tmp_path_factory.mktemp("redis")) as server:
        yield server.url


@dataclass
class RunningService:
    url: str
    redis_url: str
    data_dir: Path
    worker: subprocess.Popen
    api: subprocess.Popen

    def client(self) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=60.0)


def stop_process(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def wait_until_healthy(url: str, process: subprocess.Popen, log: Path, timeout_s=60) -> None:
    """Until the API at `url` answers /v1/healthz; RuntimeError (with its log) if it exits or
    does not answer in time."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            if httpx.get(url + "/v1/healthz", timeout=2).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        if process.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError("API did not start: " + log.read_text())
        time.sleep(0.1)


@contextmanager
def running_service(redis_url: str, data_dir: Path, log_dir: Path) -> Iterator[RunningService]:
    """A real uvicorn API process and a real RQ worker process on the Redis at `redis_url`,
    stopped on leaving."""
    env = {
        **os.environ,
        "REDIS_URL": redis_url,
        "RECON_DATA_DIR": str(data_dir),
        "RECON_MAX_UPLOAD_BYTES": str(8 << 20),
    }
    port = free_port()
    worker = subprocess.Popen(
        [sys.executable, "-m", "recon_cli.main", "worker"],
        env=env,
        cwd=REPO,
        stdout=(log_dir / "worker.log").open("w"),
        stderr=subprocess.STDOUT,
    )
    api = subprocess.Popen(
        api_command(port),
        env=env,
        cwd=REPO,
        stdout=(log_dir / "api.log").open("w"),
        stderr=subprocess.STDOUT,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_until_healthy(url, api, log_dir / "api.log")
        yield RunningService(url, redis_url, data_dir, worker, api)
    finally:
        stop_process(api)
        stop_process(worker)


@pytest.fixture(scope="session")
def service(redis_url: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[RunningService]:
    """The suite's shared API and worker, on database 0 of the suite's Redis."""
    with running_service(
        redis_url, tmp_path_factory.mktemp("store"), tmp_path_factory.mktemp("logs")
    ) as running:
        yield running
