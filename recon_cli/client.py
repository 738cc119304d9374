"""A small HTTP client for scripts: submit a capture, poll it, fetch its outputs."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import httpx

TERMINAL = {"COMPLETE", "EXECUTOR_ERROR", "SYSTEM_ERROR", "CANCELED"}


class ServiceError(RuntimeError):
    def __init__(self, response: httpx.Response) -> None:
        try:
            body = response.json()
            detail = body.get("detail", response.text)
        except ValueError:
            body, detail = None, response.text
        super().__init__(f"HTTP {response.status_code}: {detail}")
        self.status_code = response.status_code
        self.body = body


class Client:
    def __init__(self, base_url: str, timeout_s: float = 120.0) -> None:
        self.http = httpx.Client(base_url=base_url.rstrip("/"), timeout=timeout_s)

    def _check(self, response: httpx.Response) -> httpx.Response:
        if response.status_code >= 400:
            raise ServiceError(response)
        return response

    def submit(self, spec: dict[str, Any], inputs: dict[str, str | Path]) -> dict[str, Any]:
        files = [(role, (Path(p).name, Path(p).open("rb"))) for role, p in inputs.items()]
        try:
            response = self.http.post("/v1/jobs", data={"spec": json.dumps(spec)}, files=files)
        finally:
            for _, (_, handle) in files:
                handle.close()
        return self._check(response).json()

    def status(self, job_id: str) -> dict[str, Any]:
        return self._check(self.http.get(f"/v1/jobs/{job_id}")).json()

    def wait(self, job_id: str, timeout_s: float = 3600.0, poll_s: float = 0.5) -> dict[str, Any]:
        deadline = time.monotonic() + timeout_s
        while True:
            status = self.status(job_id)
            if status["state"] in TERMINAL:
                return status
            if time.monotonic() > deadline:
                raise TimeoutError(f"job {job_id} still {status['state']} after {timeout_s} s")
            time.sleep(poll_s)

    def fetch(self, job_id: str, out_dir: str | Path, names: list[str] | None = None) -> list[Path]:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        names = names or [*self.status(job_id)["outputs"]]
        paths = []
        for name in names:
            with self.http.stream("GET", f"/v1/jobs/{job_id}/outputs/{name}") as response:
                if response.status_code >= 400:
                    response.read()
                    raise ServiceError(response)
                path = out_dir / name
                with path.open("wb") as f:
                    for chunk in response.iter_bytes():
                        f.write(chunk)
            paths.append(path)
        return paths
