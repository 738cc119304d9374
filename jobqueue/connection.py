"""Redis connection and the one RQ queue every job goes through."""

from __future__ import annotations

import os

from redis import Redis
from rq import Queue
from rq.serializers import JSONSerializer

QUEUE_NAME = "recon"
GPU_QUEUE_NAME = "recon-gpu"  # served only by workers with a GPU
JOB_FUNCTION = "workers.jobs.run_job"  # by name: the service never imports the worker code


def cancel_key(job_id: str) -> str:
    """Set by the service to ask the worker running this job to stop at its next check."""
    return f"recon:cancel:{job_id}"


def finish_key(job_id: str) -> str:
    """Set by the service to ask the worker to stop early and write what it has."""
    return f"recon:finish:{job_id}"


def live_preview_key(job_id: str) -> str:
    """The running job's latest preview of its current iterate (PNG bytes, short TTL)."""
    return f"recon:live:{job_id}"


def alive_key(job_id: str) -> str:
    """Kept fresh (short TTL) by the worker while it runs this job."""
    return f"recon:alive:{job_id}"


def beating_key(job_id: str) -> str:
    """Which attempt's worker began its heartbeat: after that, a lapsed alive key means a dead
    worker at once, without the grace a worker gets to reach its first heartbeat."""
    return f"recon:beating:{job_id}"


def connect(url: str | None = None, **options) -> Redis:
    url = url or os.environ.get("REDIS_URL")
    if not url:
        raise RuntimeError(
            "REDIS_URL is not set; point it at a Redis server (redis://host:port/0)."
        )
    return Redis.from_url(url, **options)


def job_queue(connection: Redis, name: str = QUEUE_NAME) -> Queue:
    return Queue(name, connection=connection, serializer=JSONSerializer)


def gpu_workers(connection: Redis) -> int:
    """Live workers serving the GPU queue (a worker's registration lapses when it dies)."""
    from rq import Worker

    return len(Worker.all(queue=job_queue(connection, GPU_QUEUE_NAME)))
