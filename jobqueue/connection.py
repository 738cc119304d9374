"""Redis connection and the one RQ queue every job goes through."""

from __future__ import annotations

import os

from redis import Redis
from rq import Queue
from rq.serializers import JSONSerializer

QUEUE_NAME = "recon"
JOB_FUNCTION = "workers.jobs.run_job"  # by name: the service never imports the worker code


def connect(url: str | None = None) -> Redis:
    url = url or os.environ.get("REDIS_URL")
    if not url:
        raise RuntimeError(
            "REDIS_URL is not set; point it at a Redis server (redis://host:port/0)."
        )
    return Redis.from_url(url)


def job_queue(connection: Redis) -> Queue:
    return Queue(QUEUE_NAME, connection=connection, serializer=JSONSerializer)
