"""Job states (GA4GH TES names) and the status document the service returns."""

from __future__ import annotations

from enum import StrEnum

from pydantic import BaseModel, Field


class JobState(StrEnum):
    QUEUED = "QUEUED"
    INITIALIZING = "INITIALIZING"
    RUNNING = "RUNNING"
    COMPLETE = "COMPLETE"
    EXECUTOR_ERROR = "EXECUTOR_ERROR"
    SYSTEM_ERROR = "SYSTEM_ERROR"
    CANCELING = "CANCELING"
    CANCELED = "CANCELED"


TERMINAL_STATES = frozenset(
    {JobState.COMPLETE, JobState.EXECUTOR_ERROR, JobState.SYSTEM_ERROR, JobState.CANCELED}
)


class JobError(BaseModel):
    title: str
    detail: str


class JobStatus(BaseModel):
    id: str
    system: str
    state: JobState
    progress: float = Field(ge=0.0, le=1.0)
    stage: str | None = None
    timings_s: dict[str, float] = Field(default_factory=dict)
    error: JobError | None = None
    outputs: list[str] = Field(default_factory=list)
    created_at: str
    updated_at: str | None = None
    tags: list[str] = Field(default_factory=list)
    parent: str | None = Field(default=None, description="The job whose inputs this one reuses.")
    live: LiveView | None = Field(default=None, description="Set while the job runs.")


class LiveView(BaseModel):
    """While a job runs: how far its current solve has got (its preview of the current
    iterate is GET /v1/jobs/{id}/live.png)."""

    iteration: int = 0
    residual_history: list[float] = Field(
        default_factory=list, description="the current solve's residuals so far (the last 200)"
    )
    preview: bool = Field(default=False, description="whether live.png is there to fetch")
    updated_at: str | None = None
    finish_requested: bool = False


class JobList(BaseModel):
    jobs: list[JobStatus]
    next_page_token: str | None = Field(
        default=None, description="Pass as page_token for the next page; null: the last page."
    )
