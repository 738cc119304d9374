"""Job durations per system and stage, kept in Redis as histogram buckets, so workers on any
host add to one histogram and the API's /metrics reads it (no per-process files)."""

from __future__ import annotations

import math

from redis import Redis

KEY = "recon:metrics:durations"
BUCKETS_S = (0.1, 0.5, 1.0, 2.0, 5.0, 10.0, 30.0, 60.0, 120.0, 300.0, 600.0, 1800.0, 3600.0)


def _field(system: str, stage: str, part: str) -> str:
    return f"{system}|{stage}|{part}"


def record_durations(redis: Redis, system: str, timings_s: dict[str, float]) -> None:
    """A finished job's stage timings (load, setup, compile, solve, metrics, write, total)."""
    pipe = redis.pipeline(transaction=False)
    for stage, seconds in timings_s.items():
        if not math.isfinite(seconds) or seconds < 0:
            continue
        for edge in BUCKETS_S:
            if seconds <= edge:
                pipe.hincrby(KEY, _field(system, stage, f"le={edge:g}"), 1)
        pipe.hincrby(KEY, _field(system, stage, "count"), 1)
        pipe.hincrbyfloat(KEY, _field(system, stage, "sum"), seconds)
    pipe.execute()


def read_durations(redis: Redis) -> dict[tuple[str, str], dict]:
    """(system, stage) -> {"buckets": [(edge, cumulative count)...], "count": n, "sum": s}."""
    found: dict[tuple[str, str], dict] = {}
    for raw_field, raw_value in redis.hgetall(KEY).items():
        system, stage, part = raw_field.decode().split("|")
        entry = found.setdefault((system, stage), {"le": {}, "count": 0, "sum": 0.0})
        if part.startswith("le="):
            entry["le"][float(part[3:])] = int(raw_value)
        elif part == "count":
            entry["count"] = int(raw_value)
        else:
            entry["sum"] = float(raw_value)
    for entry in found.values():
        entry["buckets"] = [(edge, entry["le"].get(edge, 0)) for edge in BUCKETS_S]
    return found
