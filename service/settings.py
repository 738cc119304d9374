"""Service settings, from the environment."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from recon_io.store import default_root


@dataclass(frozen=True)
class Settings:
    redis_url: str = field(default_factory=lambda: os.environ.get("REDIS_URL", ""))
    data_dir: Path = field(default_factory=default_root)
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
    rate_limit_per_minute: int = field(
        default_factory=lambda: int(os.environ.get("RECON_RATE_LIMIT_PER_MINUTE", "0"))
    )
