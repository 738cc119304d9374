"""The reaper's grace: a job just started whose worker has not reached its first heartbeat is
left alone; once that attempt's worker has begun beating, a lapsed heartbeat settles it at
once (a killed worker's job is retried without waiting out the grace)."""

from __future__ import annotations

from datetime import UTC, datetime

from redis import Redis
from rq.job import Job
from rq.job import JobStatus as RQStatus

from jobqueue.connection import beating_key, job_queue
from jobqueue.reaper import settle_if_abandoned


def _just_started(url: str) -> tuple[Redis, Job]:
    redis = Redis.from_url(url)
    redis.flushdb()
    job = job_queue(redis).enqueue("builtins.print", "never run")
    job.started_at = datetime.now(UTC)
    job.set_status(RQStatus.STARTED)
    job.save()
    return redis, job


def _db(redis_url: str, db: int) -> str:
    return f"{redis_url.rsplit('/', 1)[0]}/{db}"


def test_a_job_whose_worker_has_not_beaten_yet_gets_its_grace(redis_url: str) -> None:
    redis, job = _just_started(_db(redis_url, 12))
    assert not settle_if_abandoned(redis, job)
    assert job.get_status(refresh=True) == RQStatus.STARTED


def test_a_lapsed_heartbeat_of_a_worker_that_had_begun_is_settled_at_once(
    redis_url: str,
) -> None:
    redis, job = _just_started(_db(redis_url, 12))
    redis.set(beating_key(job.id), 1)  # attempt 1's worker began beating, then its key lapsed
    assert settle_if_abandoned(redis, job)
    job.refresh()
    assert job.get_status() == RQStatus.QUEUED
    assert job.meta["attempts"] == 2


def test_an_earlier_attempts_marker_does_not_end_the_grace(redis_url: str) -> None:
    redis, job = _just_started(_db(redis_url, 12))
    job.meta["attempts"] = 2
    job.save_meta()
    redis.set(beating_key(job.id), 1)  # the first attempt's worker, not this one's
    assert not settle_if_abandoned(redis, job)
