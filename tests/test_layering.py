"""The layers the design promises: the API process never loads JAX, the contract imports
neither JAX nor FastAPI nor Redis (each checked in a fresh interpreter)."""

from __future__ import annotations

import subprocess
import sys

import pytest

CASES = [
    ("service.app", ("jax", "jaxlib")),
    ("api_schemas", ("jax", "jaxlib", "fastapi", "redis")),
    ("recon_io.stores", ("jax", "jaxlib")),
]


@pytest.mark.parametrize(("module", "forbidden"), CASES)
def test_importing_leaves_out(module: str, forbidden: tuple[str, ...]) -> None:
    code = (
        f"import sys, {module}\n"
        f"loaded = sorted(m for m in {forbidden!r} if m in sys.modules)\n"
        "print(','.join(loaded))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"importing {module} loaded {out.stdout.strip()}"
