"""Where a result came from: the inputs' SHA-256 as uploaded, the spec as run, the versions of
the code, the git commit when it runs from a checkout, the device JAX ran on and the host."""

from __future__ import annotations

import hashlib
import platform
import socket
from importlib import metadata
from pathlib import Path

from api_schemas import JobSpec
from api_schemas.report import Provenance

REPO = Path(__file__).resolve().parents[1]
PACKAGES = {"recon": "recon-service", "jax": "jax", "jaxlib": "jaxlib", "numpy": "numpy"}


def file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with Path(path).open("rb") as f:
        while chunk := f.read(1 << 20):
            digest.update(chunk)
    return digest.hexdigest()


def _version(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def git_commit(root: Path = REPO) -> str | None:
    """HEAD's commit when the code runs from a git checkout (read from .git, no git binary);
    None for an installed package."""
    git = root / ".git"
    try:
        head = (git / "HEAD").read_text().strip()
        if not head.startswith("ref: "):
            return head or None
        ref = head.removeprefix("ref: ")
        loose = git / ref
        if loose.is_file():
            return loose.read_text().strip()
        for line in (git / "packed-refs").read_text().splitlines():
            if line.endswith(" " + ref):
                return line.split(" ", 1)[0]
    except OSError:
        return None
    return None


def _device() -> str:
    import jax

    device = jax.devices()[0]
    return f"{device.platform}:{getattr(device, 'device_kind', device.platform)}"


def provenance(spec: JobSpec, inputs_sha256: dict[str, str]) -> Provenance:
    return Provenance(
        inputs_sha256=dict(sorted(inputs_sha256.items())),
        spec=spec.model_dump(mode="json"),
        versions={
            **{name: _version(dist) for name, dist in PACKAGES.items()},
            "python": platform.python_version(),
        },
        git_commit=git_commit(),
        device=_device(),
        host=socket.gethostname(),
    )
