"""Service settings, from the environment."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from recon_io.store import default_root


@dataclass(frozen=True)
class Settings:
    redis_url: str = field(default_factory=lambda: os.environ.get("REDIS_URL", ""))
    data_dir: Path = field(default_factory=default_root)
    # object storage (s3://bucket/prefix, any fsspec URL) for the artifacts; data_dir is then
    # this machine's cache. Options (JSON): fsspec's, e.g. {"client_kwargs": {"endpoint_url":
    # ...}} for an S3-compatible server.
    store_url: str | None = field(default_factory=lambda: os.environ.get("RECON_STORE_URL") or None)
    store_options: dict = field(
        default_factory=lambda: json.loads(os.environ.get("RECON_STORE_OPTIONS") or "{}")
    )
    max_upload_bytes: int = field(
        default_factory=lambda: int(os.environ.get("RECON_MAX_UPLOAD_BYTES", str(2 << 30)))
    )
    max_elements: int = field(
        default_factory=lambda: int(os.environ.get("RECON_MAX_ELEMENTS", str(1 << 28)))
    )
    job_timeout_s: int = field(
        default_factory=lambda: int(os.environ.get("RECON_JOB_TIMEOUT_S", str(6 * 3600)))
    )
    max_spec_bytes: int = field(
        default_factory=lambda: int(os.environ.get("RECON_MAX_SPEC_BYTES", str(64 << 10)))
    )
    # a file of `name sha256` lines (recon keys add); unset: no keys, one anonymous owner
    api_keys_file: Path | None = field(
        default_factory=lambda: (
            Path(os.environ["RECON_API_KEYS_FILE"])
            if os.environ.get("RECON_API_KEYS_FILE")
            else None
        )
    )
    # submissions are refused (507) while the store has less free space than this
    min_free_bytes: int = field(
        default_factory=lambda: int(os.environ.get("RECON_MIN_FREE_BYTES", str(256 << 20)))
    )
    # how often the API queues stored jobs that Redis lost (after an outage or a crash)
    reconcile_every_s: float = field(
        default_factory=lambda: float(os.environ.get("RECON_RECONCILE_EVERY_S", "60"))
    )
    # how often the API's sweeper looks for jobs whose worker's heartbeat lapsed
    sweep_every_s: float = field(
        default_factory=lambda: float(os.environ.get("RECON_SWEEP_EVERY_S", "5"))
    )
    rate_limit_per_minute: int = field(
        default_factory=lambda: int(os.environ.get("RECON_RATE_LIMIT_PER_MINUTE", "0"))
    )
