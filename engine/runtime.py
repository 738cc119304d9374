"""Process-wide JAX settings: 64-bit types available, persistent compilation cache.

Every array the engine makes is given an explicit dtype, so enabling x64 changes nothing for
float32 work; it only lets `precision: "float64"` really compute in float64.
"""

from __future__ import annotations

import os
from pathlib import Path

import jax
import numpy as np

_configured = False


def configure() -> None:
    global _configured
    if _configured:
        return
    jax.config.update("jax_enable_x64", True)
    cache_dir = os.environ.get("RECON_JAX_CACHE_DIR") or str(
        Path.home() / ".cache" / "recon" / "jax"
    )
    if cache_dir != "off":
        Path(cache_dir).mkdir(parents=True, exist_ok=True)
        jax.config.update("jax_compilation_cache_dir", cache_dir)
        # Every kernel is written, the eager ops' tiny executables too: a fresh process (each
        # `recon run`, a restarted worker) then reads them instead of compiling them again.
        # Writing only those that took 0.1 s or more made a cold run faster (the
        # multi_exposure zoo sample 95 -> 86 s) but a warm one slower (47 -> 51 s), and the
        # whole test run, whose service and CLI processes read what others wrote, no faster
        # (21.9 -> 22.1 min cold, with two unrelated savings of about a minute in it)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    _configured = True


def real_dtype(precision: str) -> np.dtype:
    return {"float32": np.dtype(np.float32), "float64": np.dtype(np.float64)}[precision]
