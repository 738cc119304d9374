"""`recon worker`: an RQ worker that never forks (JAX and fork do not mix).

SimpleWorker runs each job in its own process; the compiled solvers then stay warm in memory
between jobs, and JAX's persistent compilation cache covers a restarted worker. So that a
long-lived worker does not grow without bound, it exits after `max_jobs` jobs or once its
resident memory passes `max_rss_mb` after a job (`recon serve` starts a fresh one).
"""

from __future__ import annotations

import resource

from rq import SimpleWorker
from rq.serializers import JSONSerializer

from jobqueue import connect, job_queue
from jobqueue.connection import GPU_QUEUE_NAME

JOB_TIMEOUT_S = 6 * 3600


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


class ReconWorker(SimpleWorker):
    max_rss_mb: float | None = None

    # RQ's command channel (a pub/sub thread) is not used: jobs are canceled through the
    # service's own cancel key, and closing that channel held a burst worker's exit for 60 s.
    def subscribe(self) -> None:
        pass

    def unsubscribe(self) -> None:
        pass

    def execute_job(self, job, queue):
        result = super().execute_job(job, queue)
        if self.max_rss_mb is not None and peak_rss_mb() > self.max_rss_mb:
            self.log.info(
                "peak memory %.0f MB is over %.0f MB: stopping to be replaced",
                peak_rss_mb(),
                self.max_rss_mb,
            )
            self._stop_requested = True
        return result


def has_gpu() -> bool:
    import jax

    try:
        return bool(jax.devices("gpu"))
    except RuntimeError:
        return False


def run_worker(
    redis_url: str | None = None,
    burst: bool = False,
    max_jobs: int | None = None,
    max_rss_mb: float | None = None,
    device: str = "auto",
) -> None:
    """device: gpu serves the GPU queue first, then the shared one; cpu the shared one only;
    auto: gpu when JAX sees one."""
    from workers.jobs import alive_ttl_s

    try:
        alive_ttl_s()  # a bad setting stops the worker here, not each job it takes
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    connection = connect(redis_url)
    gpu = has_gpu() if device == "auto" else device == "gpu"
    queues = [job_queue(connection)]
    if gpu:
        queues.insert(0, job_queue(connection, GPU_QUEUE_NAME))
    worker = ReconWorker(queues, connection=connection, serializer=JSONSerializer)
    worker.max_rss_mb = max_rss_mb
    worker.work(burst=burst, with_scheduler=False, max_jobs=max_jobs)
