"""Map an RQ job and the meta the worker writes onto the service's JobStatus (TES states)."""

from __future__ import annotations

from rq.job import Job
from rq.job import JobStatus as RQStatus

from api_schemas import JobState, JobStatus
from api_schemas.jobs import JobError, LiveView


def _state(job: Job) -> JobState:
    status = job.get_status(refresh=False)
    meta = job.meta
    if status in (RQStatus.QUEUED, RQStatus.DEFERRED, RQStatus.SCHEDULED, None):
        return JobState.QUEUED
    if status == RQStatus.STARTED:
        if meta.get("cancel_requested"):
            return JobState.CANCELING
        return (
            JobState.INITIALIZING
            if meta.get("stage") in (None, "initializing")
            else JobState.RUNNING
        )
    if status == RQStatus.FINISHED:
        return JobState.COMPLETE
    if status in (RQStatus.STOPPED, RQStatus.CANCELED):
        return JobState.CANCELED
    # FAILED: the worker says which kind; a job failed without a word is a dead worker's.
    return JobState(meta.get("error_state", JobState.SYSTEM_ERROR))


def job_status(job: Job, outputs: list[str]) -> JobStatus:
    meta = job.meta
    state = _state(job)
    error = None
    if state in (JobState.EXECUTOR_ERROR, JobState.SYSTEM_ERROR):
        error = JobError(
            title=meta.get("error_title", "The worker stopped"),
            detail=meta.get(
                "error_detail",
                "the worker running this job stopped before reporting; submit the job again.",
            ),
        )
    return JobStatus(
        id=job.id,
        system=meta.get("system", "unknown"),
        state=state,
        progress=1.0 if state == JobState.COMPLETE else float(meta.get("progress", 0.0)),
        stage=meta.get("stage"),
        timings_s=meta.get("timings_s", {}),
        error=error,
        outputs=outputs if state == JobState.COMPLETE else [],
        created_at=meta.get("created_at", ""),
        updated_at=meta.get("updated_at"),
        live=LiveView(**meta["live"]) if state == JobState.RUNNING and "live" in meta else None,
    )
