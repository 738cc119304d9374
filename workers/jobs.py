"""The RQ job function. It runs inside a non-forking worker, so JAX is initialised in the
worker's own process and never inherited across a fork."""

from __future__ import annotations

import os
import re
import threading
import time
from datetime import UTC, datetime

from redis.exceptions import RedisError
from rq import get_current_job
from rq.timeouts import JobTimeoutException

from api_schemas import InputProblem, JobState, parse_spec
from jobqueue.connection import (
    alive_key,
    beating_key,
    cancel_key,
    finish_key,
    live_preview_key,
)
from jobqueue.durations import record_durations
from jobqueue.job_index import JobIndex
from recon_io.store import JobStore
from recon_io.stores import open_store
from workers.pipeline import run_files

CANCEL_CHECK_S = 0.2
BEATING_TTL_S = 7 * 24 * 3600  # only so that a marker of a job Redis forgets does not linger
LIVE_EVERY_S, LIVE_TTL_S, LIVE_RESIDUALS = 2.0, 3600, 200
SERVER_PATH = re.compile(r"/[^\s'\"]+")


class JobCanceled(Exception):
    """The service asked for this job to stop (POST /v1/jobs/{id}/cancel)."""


def _now() -> str:
    return datetime.now(UTC).isoformat()


class _MetaWriter:
    """Writes stage and progress to the job's meta, at most every 0.2 s for progress, and
    checks for a cancel request as often: the solvers call progress between chunks of
    iterations, so a canceled job stops within one of them."""

    def __init__(self, job) -> None:
        self.job = job
        self.last = 0.0
        self.last_cancel_check = 0.0

    def check_cancel(self) -> None:
        if self.job.connection.exists(cancel_key(self.job.id)):
            raise JobCanceled(self.job.id)

    def update(self, **fields) -> None:
        self.job.meta.update(fields, updated_at=_now())
        self.job.save_meta()

    def stage(self, name: str) -> None:
        self.update(stage=name)

    def progress(self, fraction: float) -> None:
        now = time.monotonic()
        if now - self.last_cancel_check >= CANCEL_CHECK_S:
            self.last_cancel_check = now
            self.check_cancel()
        if fraction >= 1.0 or now - self.last >= 0.2:
            self.last = now
            self.update(progress=round(min(max(fraction, 0.0), 1.0), 4))


class _LiveWriter:
    """The running solve as the dashboard shows it: the current iterate as a PNG in Redis and
    the residuals so far in the job's meta, at most every LIVE_EVERY_S; and whether a finish
    was asked for (checked as often as a cancel)."""

    def __init__(self, job, meta: _MetaWriter) -> None:
        self.job, self.meta = job, meta
        self.last_shown = -float("inf")
        self.last_check = -float("inf")
        self.finish = False

    def observe(self, iterate, residuals: list[float]) -> None:
        now = time.monotonic()
        if now - self.last_shown < LIVE_EVERY_S:
            return
        self.last_shown = now
        from recon_io.writers import preview_png

        png = preview_png(iterate())
        if png is not None:
            self.job.connection.set(live_preview_key(self.job.id), png, ex=LIVE_TTL_S)
        self.meta.update(
            live={
                "iteration": len(residuals),
                "residual_history": [float(r) for r in residuals[-LIVE_RESIDUALS:]],
                "preview": png is not None,
                "updated_at": _now(),
                "finish_requested": self.finish,
            }
        )

    def finish_requested(self) -> bool:
        now = time.monotonic()
        if not self.finish and now - self.last_check >= CANCEL_CHECK_S:
            self.last_check = now
            self.finish = bool(self.job.connection.exists(finish_key(self.job.id)))
        return self.finish


def alive_ttl_s() -> int:
    """Seconds a worker's heartbeat key lives (RECON_WORKER_ALIVE_TTL_S, default 10): a killed
    worker's job is noticed that much later; renewed three times per TTL, at most every 2 s."""
    raw = os.environ.get("RECON_WORKER_ALIVE_TTL_S", "10")
    try:
        ttl = int(raw)
    except ValueError:
        ttl = 0
    if ttl < 1:
        raise ValueError(
            f"RECON_WORKER_ALIVE_TTL_S must be a whole number of seconds >= 1, not {raw!r}"
        )
    return ttl


class _Heartbeat:
    """While the job runs, a key with a short TTL says its worker is alive; a killed worker's
    key lapses within alive_ttl_s(), and the service then retries or fails the job."""

    def __init__(self, job) -> None:
        self.job = job
        self.ttl = alive_ttl_s()
        self.every_s = min(2.0, self.ttl / 3)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._beat, daemon=True)

    def _beat(self) -> None:
        while not self.stop.is_set():
            self.job.connection.set(alive_key(self.job.id), os.getpid(), ex=self.ttl)
            self.stop.wait(self.every_s)

    def __enter__(self) -> _Heartbeat:
        self.job.connection.set(alive_key(self.job.id), os.getpid(), ex=self.ttl)
        attempt = int(self.job.meta.get("attempts", 1))
        self.job.connection.set(beating_key(self.job.id), attempt, ex=BEATING_TTL_S)
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join(timeout=5)
        self.job.connection.delete(alive_key(self.job.id), beating_key(self.job.id))


def run_job(job_id: str) -> dict:
    job = get_current_job()
    meta = _MetaWriter(job)
    meta.update(stage="initializing", progress=0.0, worker_pid=os.getpid())
    index = JobIndex(job.connection)
    index.set_state(job_id, "RUNNING")
    store = _IndexedStore(open_store(), index)
    with _Heartbeat(job):
        try:
            return _run(job_id, job, meta, store)
        finally:
            job.connection.delete(live_preview_key(job_id), finish_key(job_id))


class _IndexedStore:
    """The store, with save_final also moving the job to its final state in the job index."""

    def __init__(self, store: JobStore, index: JobIndex) -> None:
        self._store = store
        self.save_final = index.final_saver(store.save_final)

    def __getattr__(self, name: str):
        return getattr(self._store, name)


def _reason(exc: OSError) -> str:
    """What went wrong, without the server's paths that an OSError's message names."""
    return exc.strerror or SERVER_PATH.sub("<file>", str(exc)) or type(exc).__name__


def _fail(
    store: JobStore, job_id: str, meta: _MetaWriter, state: JobState, title: str, detail: str
):
    meta.update(error_state=state.value, error_title=title, error_detail=detail)
    try:  # a failed job has no outputs: none half-written, none from before the failure
        store.discard_outputs(job_id)
    except OSError:
        pass  # the store itself is failing; the final state below says so
    store.save_final(job_id, state.value)


def _run(job_id: str, job, meta: _MetaWriter, store: JobStore) -> dict:
    try:
        meta.check_cancel()  # canceled between dequeue and start
        spec = parse_spec(store.load_spec(job_id))
        from engine.live import live  # imports JAX, in this process only

        shown = _LiveWriter(job, meta)
        with live(observe=shown.observe, finish_requested=shown.finish_requested):
            report = run_files(
                spec,
                store.input_paths(job_id),
                store.outputs_dir(job_id),
                progress=meta.progress,
                stage=meta.stage,
                stored=True,
                inputs_sha256=(store.load_record(job_id) or {}).get("inputs_sha256"),
            )
        store.publish_outputs(job_id)
    except JobCanceled:
        _fail(store, job_id, meta, JobState.CANCELED, "Canceled", "the job was canceled.")
        raise
    except JobTimeoutException:
        _fail(
            store,
            job_id,
            meta,
            JobState.SYSTEM_ERROR,
            "Timed out",
            f"the job ran past its time limit of {job.timeout} s and was stopped; raise "
            "RECON_JOB_TIMEOUT_S or give recon.time_budget_s.",
        )
        raise
    except InputProblem as exc:
        _fail(store, job_id, meta, JobState.EXECUTOR_ERROR, "Invalid input", exc.detail)
        raise
    except OSError as exc:
        _fail(
            store,
            job_id,
            meta,
            JobState.SYSTEM_ERROR,
            "Storage failed",
            f"the worker could not read or write the job's files ({_reason(exc)}).",
        )
        raise
    except Exception as exc:
        from engine.errors import SolverDiverged

        title = "Solver diverged" if isinstance(exc, SolverDiverged) else "Reconstruction failed"
        _fail(store, job_id, meta, JobState.EXECUTOR_ERROR, title, str(exc) or type(exc).__name__)
        raise
    meta.job.meta.pop("live", None)
    meta.update(
        stage="done", progress=1.0, timings_s=report.timings_s, finished_early=report.finished_early
    )
    store.save_final(job_id, JobState.COMPLETE.value)
    try:
        record_durations(job.connection, spec.system, report.timings_s)
    except RedisError:
        pass  # the job is done and stored; a lost histogram sample is not worth failing it
    return {"residual": report.residual, "timings_s": report.timings_s}
