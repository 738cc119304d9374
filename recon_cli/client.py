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
    def __init__(self, base_url: str, timeout_s: float = 120.0, api_key: str | None = None) -> None:
        headers = {"Authorization": f"Bearer {api_key}"} if api_key else {}
        self.http = httpx.Client(base_url=base_url.rstrip("/"), timeout=timeout_s, headers=headers)

    def _check(self, response: httpx.Response) -> httpx.Response:
        if response.status_code >= 400:
            raise ServiceError(response)
        return response

    def submit(
        self,
        spec: dict[str, Any],
        inputs: dict[str, str | Path],
        tags: list[str] | None = None,
        idempotency_key: str | None = None,
    ) -> dict[str, Any]:
        files = [(role, (Path(p).name, Path(p).open("rb"))) for role, p in inputs.items()]
        data = {"spec": json.dumps(spec)}
        if tags:
            data["tags"] = json.dumps(tags)
        headers = {"Idempotency-Key": idempotency_key} if idempotency_key else {}
        try:
            response = self.http.post("/v1/jobs", data=data, files=files, headers=headers)
        finally:
            for _, (_, handle) in files:
                handle.close()
        return self._check(response).json()

    def jobs(
        self,
        state: str | None = None,
        system: str | None = None,
        tag: str | None = None,
        since: str | None = None,
    ) -> list[dict[str, Any]]:
        """Every job matching the filters, newest first (all pages); since: an ISO time."""
        params = {k: v for k, v in {"state": state, "system": system, "tag": tag}.items() if v}
        params["limit"] = 200
        found: list[dict[str, Any]] = []
        while True:
            page = self._check(self.http.get("/v1/jobs", params=params)).json()
            found += [j for j in page["jobs"] if since is None or j["created_at"] >= since]
            if not page["next_page_token"]:
                return found
            params["page_token"] = page["next_page_token"]

    def cancel(self, job_id: str) -> dict[str, Any]:
        return self._check(self.http.post(f"/v1/jobs/{job_id}/cancel")).json()

    def finish(self, job_id: str) -> dict[str, Any]:
        """Ask a running job to stop early and write its outputs from its current iterate."""
        return self._check(self.http.post(f"/v1/jobs/{job_id}/finish")).json()

    def reprocess(
        self, job_id: str, spec: dict[str, Any], tags: list[str] | None = None
    ) -> dict[str, Any]:
        body: dict[str, Any] = {"spec": spec}
        if tags is not None:
            body["tags"] = tags
        return self._check(self.http.post(f"/v1/jobs/{job_id}/reprocess", json=body)).json()

    def report(self, job_id: str) -> dict[str, Any]:
        return self._check(self.http.get(f"/v1/jobs/{job_id}/outputs/report.json")).json()

    def status(self, job_id: str) -> dict[str, Any]:
        return self._check(self.http.get(f"/v1/jobs/{job_id}")).json()

    def wait(
        self,
        job_id: str,
        timeout_s: float = 3600.0,
        poll_s: float = 0.5,
        on_status=None,
    ) -> dict[str, Any]:
        return self.wait_all([job_id], timeout_s, poll_s, on_status)[job_id]

    def wait_all(
        self,
        job_ids: list[str],
        timeout_s: float = 3600.0,
        poll_s: float = 0.5,
        on_status=None,
    ) -> dict[str, dict[str, Any]]:
        """Poll until every job has ended; on_status(statuses) after each round."""
        deadline = time.monotonic() + timeout_s
        statuses: dict[str, dict[str, Any]] = {}
        while True:
            for job_id in job_ids:
                if statuses.get(job_id, {}).get("state") not in TERMINAL:
                    statuses[job_id] = self.status(job_id)
            if on_status is not None:
                on_status(statuses)
            if all(s["state"] in TERMINAL for s in statuses.values()):
                return statuses
            if time.monotonic() > deadline:
                running = [j for j, s in statuses.items() if s["state"] not in TERMINAL]
                raise TimeoutError(f"{len(running)} jobs still running after {timeout_s} s")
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
