"""A job whose worker died (SIGKILL, out of memory, a lost host) is retried once, then ends
SYSTEM_ERROR; it never stays RUNNING.

RQ's own abandoned-job cleanup for a non-forking worker waits for the job's whole timeout (six
hours here), so the worker keeps a short-lived key fresh while it runs a job
(workers.jobs._Heartbeat) and whoever looks at a STARTED job whose key has lapsed settles it.
"""

from __future__ import annotations

import logging
import threading
import time
from datetime import UTC, datetime

from redis import Redis
from redis.exceptions import RedisError
from rq.exceptions import NoSuchJobError
from rq.job import Job
from rq.job import JobStatus as RQStatus
from rq.registry import FailedJobRegistry, StartedJobRegistry
from rq.serializers import JSONSerializer

from api_schemas import JobState
from jobqueue.connection import alive_key, beating_key, job_queue

logger = logging.getLogger(__name__)
GRACE_S = 15.0  # from the start of a job to its first heartbeat (beating_key ends it sooner)
MAX_ATTEMPTS = 2


def settle_if_abandoned(redis: Redis, job: Job, on_final=None) -> bool:
    """True when the job was abandoned and has now been requeued or failed."""
    if job.get_status(refresh=False) != RQStatus.STARTED or redis.exists(alive_key(job.id)):
        return False
    attempts = int(job.meta.get("attempts", 1))
    started = job.started_at
    beating = redis.get(beating_key(job.id)) == str(attempts).encode()
    if started is not None and not beating:
        if started.tzinfo is None:
            started = started.replace(tzinfo=UTC)
        if (datetime.now(UTC) - started).total_seconds() < GRACE_S:
            return False
    if not redis.set(f"recon:settle:{job.id}", 1, nx=True, ex=30):
        return False  # another request is settling it
    queue = job_queue(redis, job.origin) if job.origin else job_queue(redis)
    StartedJobRegistry(queue=queue).remove_executions(job)
    now = datetime.now(UTC).isoformat()
    if attempts < MAX_ATTEMPTS:
        job.meta.update(
            attempts=attempts + 1,
            stage=None,
            progress=0.0,
            updated_at=now,
            retried_because="its worker stopped mid-job",
        )
        job.save_meta()
        queue.enqueue_job(job)
        return True
    job.meta.update(
        error_state=JobState.SYSTEM_ERROR.value,
        error_title="Worker lost",
        error_detail=(
            f"the worker running this job stopped (killed or crashed) on all {attempts} "
            "attempts; the capture may need more memory than a worker has."
        ),
        updated_at=now,
    )
    job.save_meta()
    job.set_status(RQStatus.FAILED)
    FailedJobRegistry(queue=queue).add(job, ttl=job.failure_ttl)
    if on_final is not None:
        on_final(job.id, JobState.SYSTEM_ERROR.value)
    return True


def settle_all(redis: Redis, queue_names: list[str], on_final=None) -> int:
    """Settle every abandoned job in these queues' started registries; how many."""
    settled = 0
    for name in queue_names:
        registry = StartedJobRegistry(queue=job_queue(redis, name))
        for job_id in registry.get_job_ids(cleanup=False):
            try:
                job = Job.fetch(job_id, connection=redis, serializer=JSONSerializer)
            except NoSuchJobError:
                continue
            settled += settle_if_abandoned(redis, job, on_final)
    return settled


class Sweeper:
    """A background thread that settles abandoned jobs every `every_s`, so a dead worker's job
    is retried even when no client is looking at it; and, every `reconcile_every_s`, calls
    `reconcile` (which queues stored jobs that Redis does not hold)."""

    def __init__(
        self,
        redis: Redis,
        queue_names: list[str],
        on_final=None,
        every_s=5.0,
        reconcile=None,
        reconcile_every_s=60.0,
    ):
        self.args = (redis, queue_names, on_final)
        self.every_s = every_s
        self.reconcile = reconcile
        self.reconcile_every_s = reconcile_every_s
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        last_reconcile = time.monotonic()
        while not self.stop.wait(self.every_s):
            try:
                settle_all(*self.args)
                if self.reconcile and time.monotonic() - last_reconcile >= self.reconcile_every_s:
                    last_reconcile = time.monotonic()
                    self.reconcile()
            except RedisError as exc:  # Redis away for a moment: the next sweep tries again
                logger.warning("sweeping jobs failed, Redis unavailable: %s", exc)
            except Exception:
                logger.exception("sweeping jobs failed")

    def start(self) -> Sweeper:
        self.thread.start()
        return self

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=10)
