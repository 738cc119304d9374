"""The RQ job function. It runs inside a non-forking worker, so JAX is initialised in the
worker's own process and never inherited across a fork."""

from __future__ import annotations

import os
import time
from datetime import UTC, datetime

from rq import get_current_job

from api_schemas import InputProblem, JobState, parse_spec
from recon_io.store import JobStore
from workers.pipeline import run_files


def _now() -> str:
    return datetime.now(UTC).isoformat()


class _MetaWriter:
    """Writes stage and progress to the job's meta, at most every 0.2 s for progress."""

    def __init__(self, job) -> None:
        self.job = job
        self.last = 0.0

    def update(self, **fields) -> None:
        self.job.meta.update(fields, updated_at=_now())
        self.job.save_meta()

    def stage(self, name: str) -> None:
        self.update(stage=name)

    def progress(self, fraction: float) -> None:
        now = time.monotonic()
        if fraction >= 1.0 or now - self.last >= 0.2:
            self.last = now
            self.update(progress=round(min(max(fraction, 0.0), 1.0), 4))


def run_job(job_id: str) -> dict:
    job = get_current_job()
    meta = _MetaWriter(job)
    meta.update(stage="initializing", progress=0.0, worker_pid=os.getpid())
    store = JobStore()
    try:
        spec = parse_spec(store.load_spec(job_id))
        report = run_files(
            spec,
            store.input_paths(job_id),
            store.outputs_dir(job_id),
            progress=meta.progress,
            stage=meta.stage,
        )
    except InputProblem as exc:
        meta.update(
            error_state=JobState.EXECUTOR_ERROR.value,
            error_title="Invalid input",
            error_detail=exc.detail,
        )
        raise
    except OSError as exc:
        meta.update(
            error_state=JobState.SYSTEM_ERROR.value,
            error_title="Storage failed",
            error_detail=f"the worker could not read or write the job's files: {exc}.",
        )
        raise
    except Exception as exc:
        from engine.errors import SolverDiverged

        title = "Solver diverged" if isinstance(exc, SolverDiverged) else "Reconstruction failed"
        meta.update(
            error_state=JobState.EXECUTOR_ERROR.value,
            error_title=title,
            error_detail=str(exc) or type(exc).__name__,
        )
        raise
    meta.update(stage="done", progress=1.0, timings_s=report.timings_s)
    return {"residual": report.residual, "timings_s": report.timings_s}
