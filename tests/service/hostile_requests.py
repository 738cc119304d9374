"""Helpers for the hardening tests: an API process of its own (with its own Redis, limits or a
file-size cap), the bodies of hostile requests, and the API's peak memory."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np

from jobqueue.embedded import free_port
from recon_cli.serve import api_command
from tests.conftest import REPO, stop_process, wait_until_healthy


@dataclass
class ApiProcess:
    url: str
    process: subprocess.Popen
    log: Path
    data_dir: Path

    def client(self, timeout: float = 60.0) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=timeout)

    def peak_rss_mb(self) -> float:
        """The process's high-water mark of resident memory (VmHWM), MB."""
        for line in Path(f"/proc/{self.process.pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
        raise RuntimeError("no VmHWM")


@contextlib.contextmanager
def api_process(
    tmp_path: Path, redis_url: str, prefix: tuple[str, ...] = (), **env: str
) -> Iterator[ApiProcess]:
    """A real uvicorn API process; prefix: e.g. prlimit, to run it under a resource limit."""
    data_dir = tmp_path / "store"
    log = tmp_path / "api.log"
    port = free_port()
    full_env = {
        **os.environ,
        "REDIS_URL": redis_url,
        "RECON_DATA_DIR": str(data_dir),
        "RECON_MIN_FREE_BYTES": "0",
        **env,
    }
    process = subprocess.Popen(
        [*prefix, *api_command(port)],
        env=full_env,
        cwd=REPO,
        stdout=log.open("w"),
        stderr=subprocess.STDOUT,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_until_healthy(url, process, log)
        yield ApiProcess(url, process, log, data_dir)
    finally:
        stop_process(process)


def npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def part(role: str, content: bytes, name: str | None = None) -> tuple:
    return (role, (name or f"{role}.bin", content, "application/octet-stream"))


def stored_jobs(data_dir: Path) -> list[str]:
    jobs = data_dir / "jobs"
    return sorted(p.name for p in jobs.iterdir()) if jobs.is_dir() else []


def staged(data_dir: Path) -> list[Path]:
    staging = data_dir / "staging"
    return sorted(staging.rglob("*")) if staging.is_dir() else []
