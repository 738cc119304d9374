"""Captures as the API takes them (multipart .npy parts) and waiting for a job to end."""

from __future__ import annotations

import io
import time

import numpy as np

TERMINAL = {"COMPLETE", "EXECUTOR_ERROR", "SYSTEM_ERROR", "CANCELED"}


def npy_bytes(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array)
    return buf.getvalue()


def capture_files(capture: dict[str, np.ndarray]) -> list:
    return [
        (role, (f"{role}.npy", npy_bytes(a), "application/octet-stream"))
        for role, a in capture.items()
    ]


def wait_for_job(client, job_id: str, timeout_s: float = 120.0) -> dict:
    """The job's status once it ends, with the states seen on the way (seen_states)."""
    deadline = time.monotonic() + timeout_s
    seen_states = []
    while time.monotonic() < deadline:
        status = client.get(f"/v1/jobs/{job_id}").json()
        seen_states.append(status["state"])
        if status["state"] in TERMINAL:
            status["seen_states"] = seen_states
            return status
        time.sleep(0.1)
    raise AssertionError(f"job {job_id} did not finish: {seen_states[-5:]}")
