"""`recon worker`: an RQ worker that never forks (JAX and fork do not mix).

SimpleWorker runs each job in its own process; the compiled solvers then stay warm in memory
between jobs, and JAX's persistent compilation cache covers a restarted worker.
"""

from __future__ import annotations

from rq import SimpleWorker
from rq.serializers import JSONSerializer

from jobqueue import connect, job_queue

JOB_TIMEOUT_S = 6 * 3600


def run_worker(redis_url: str | None = None, burst: bool = False) -> None:
    connection = connect(redis_url)
    worker = SimpleWorker([job_queue(connection)], connection=connection, serializer=JSONSerializer)
    worker.work(burst=burst, with_scheduler=False)
