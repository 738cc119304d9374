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
        # Only kernels that took 0.1 s or more to compile are written: a capture's eager
        # array ops each compile a tiny executable per shape (7707 entries in one test run),
        # cheaper to compile again than to serialise and write. The multi_exposure zoo test
        # sample, cold: 95 s writing every one (359 entries), 86 s at 0.1 (52), 82 s at 0.5
        # (11); read back warm 47 s at 0, 51 s at 0.1
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.1)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    _configured = True


def real_dtype(precision: str) -> np.dtype:
    return {"float32": np.dtype(np.float32), "float64": np.dtype(np.float64)}[precision]
