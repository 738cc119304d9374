"""The artifact store: one folder per job, with server-made names only.

<root>/jobs/<id>/spec.json
<root>/jobs/<id>/inputs/<role>.npy     (validated, converted at upload)
<root>/jobs/<id>/outputs/<name>
"""

from __future__ import annotations

import json
import os
import re
import shutil
import uuid
from pathlib import Path

import numpy as np

from api_schemas import JobSpec

_JOB_ID = re.compile(r"^[0-9a-f]{32}$")


def default_root() -> Path:
    return Path(os.environ.get("RECON_DATA_DIR", "var/recon")).resolve()


class JobStore:
    def __init__(self, root: str | Path | None = None) -> None:
        self.root = Path(root) if root is not None else default_root()
        (self.root / "jobs").mkdir(parents=True, exist_ok=True)
        (self.root / "staging").mkdir(parents=True, exist_ok=True)

    @staticmethod
    def new_id() -> str:
        return uuid.uuid4().hex

    @staticmethod
    def valid_id(job_id: str) -> bool:
        return bool(_JOB_ID.match(job_id))

    def job_dir(self, job_id: str) -> Path:
        if not self.valid_id(job_id):
            raise KeyError(job_id)
        return self.root / "jobs" / job_id

    def staging_dir(self, job_id: str) -> Path:
        path = self.root / "staging" / job_id
        path.mkdir(parents=True, exist_ok=True)
        return path

    def inputs_dir(self, job_id: str) -> Path:
        return self.job_dir(job_id) / "inputs"

    def outputs_dir(self, job_id: str) -> Path:
        return self.job_dir(job_id) / "outputs"

    def save_job(self, job_id: str, spec: JobSpec, arrays: dict[str, np.ndarray]) -> None:
        """Store the spec and inputs durably (fsync) before the job may be queued."""
        staged = self.staging_dir(job_id) / "job"
        (staged / "inputs").mkdir(parents=True, exist_ok=True)
        for role, array in arrays.items():
            with (staged / "inputs" / f"{role}.npy").open("wb") as f:
                np.save(f, array)
                f.flush()
                os.fsync(f.fileno())
        with (staged / "spec.json").open("w") as f:
            f.write(spec.model_dump_json())
            f.flush()
            os.fsync(f.fileno())
        os.replace(staged, self.job_dir(job_id))
        shutil.rmtree(staged.parent, ignore_errors=True)

    def load_spec(self, job_id: str) -> dict:
        return json.loads((self.job_dir(job_id) / "spec.json").read_text())

    def input_paths(self, job_id: str) -> dict[str, Path]:
        return {p.stem: p for p in sorted(self.inputs_dir(job_id).glob("*.npy"))}

    def list_outputs(self, job_id: str) -> list[str]:
        out = self.outputs_dir(job_id)
        if not out.is_dir():
            return []
        return sorted(p.name for p in out.iterdir() if p.is_file() and not p.name.startswith("."))
