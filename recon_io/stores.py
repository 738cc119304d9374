"""Which artifact store a process uses: the local one, or an object store with a local cache.
Above both store modules, so that neither imports the other."""

from __future__ import annotations

import json
import os
from pathlib import Path

from recon_io.remote_store import RemoteJobStore
from recon_io.store import JobStore


def open_store(
    root: str | Path | None = None, url: str | None = None, options: dict | None = None
) -> JobStore:
    """The local store at `root`, or, with a URL (RECON_STORE_URL: s3://bucket/prefix or any
    fsspec URL), that object store with `root` as this machine's cache."""
    url = url if url is not None else os.environ.get("RECON_STORE_URL") or None
    if url is None:
        return JobStore(root)
    if options is None:
        options = json.loads(os.environ.get("RECON_STORE_OPTIONS") or "{}")
    return RemoteJobStore(url, root, options)
