"""The job queue: RQ on Redis with the JSON serialiser, shared by the service and the workers."""

from jobqueue.connection import QUEUE_NAME, connect, job_queue
from jobqueue.status import job_status

__all__ = ["QUEUE_NAME", "connect", "job_queue", "job_status"]
