"""GET /metrics in Prometheus' text format: jobs by state and system, queue depth per queue,
job durations per system and stage, live workers, upload bytes, responses by status class.

Counts that live in Redis (jobs, queues, workers, the workers' duration histograms) are read
when scraped, so every API replica reports the same; upload bytes and responses are this
process's own counters (scrape each replica).
"""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, generate_latest
from prometheus_client.core import GaugeMetricFamily, HistogramMetricFamily
from prometheus_client.registry import Collector
from redis import Redis
from rq import Queue, Worker

from jobqueue.durations import read_durations
from jobqueue.job_index import TERMINAL, JobIndex

INDEXED_STATES = ("QUEUED", "RUNNING", *TERMINAL)


class _FromRedis(Collector):
    def __init__(self, redis: Redis, index: JobIndex, queues: list[Queue], systems: list[str]):
        self.redis, self.index, self.queues, self.systems = redis, index, queues, systems

    def collect(self):
        jobs = GaugeMetricFamily(
            "recon_jobs",
            "Jobs by state (QUEUED, RUNNING or the final state, as indexed) and system",
            labels=["state", "system"],
        )
        for (state, system), n in self.index.counts(self.systems, list(INDEXED_STATES)).items():
            jobs.add_metric([state, system], n)
        yield jobs
        depth = GaugeMetricFamily("recon_queue_depth", "Jobs waiting per queue", labels=["queue"])
        for queue in self.queues:
            depth.add_metric([queue.name], queue.count)
        yield depth
        yield GaugeMetricFamily(
            "recon_workers_alive", "Workers registered and alive", Worker.count(self.redis)
        )
        durations = HistogramMetricFamily(
            "recon_job_duration_seconds",
            "Finished jobs' time per stage (load, setup, compile, solve, metrics, write, total)",
            labels=["system", "stage"],
        )
        for (system, stage), entry in sorted(read_durations(self.redis).items()):
            buckets = [(str(float(edge)), count) for edge, count in entry["buckets"]]
            durations.add_metric(
                [system, stage], [*buckets, ("+Inf", entry["count"])], entry["sum"]
            )
        yield durations


class ServiceMetrics:
    def __init__(self, redis: Redis, index: JobIndex, queues: list[Queue], systems: list[str]):
        self.registry = CollectorRegistry()
        self.upload_bytes = Counter(
            "recon_upload_bytes", "Bytes of input files received", registry=self.registry
        )
        self.responses = Counter(
            "recon_http_responses",
            "Responses by status class",
            ["status_class"],
            registry=self.registry,
        )
        self.registry.register(_FromRedis(redis, index, queues, systems))

    def render(self) -> bytes:
        return generate_latest(self.registry)
