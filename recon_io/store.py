"""The artifact store: one folder per job, with server-made names only.

<root>/jobs/<id>/spec.json
<root>/jobs/<id>/record.json           (owner, tags, system, created_at, parent: the durable
                                        job record, beside Redis's)
<root>/jobs/<id>/inputs/<role>.npy     (validated, converted at upload)
<root>/jobs/<id>/outputs/<name>
"""

from __future__ import annotations

import json
import os
import re
import shutil
import uuid
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from api_schemas import JobSpec

_JOB_ID = re.compile(r"^[0-9a-f]{32}$")


def default_root() -> Path:
    return Path(os.environ.get("RECON_DATA_DIR", "var/recon")).resolve()


def _write_synced(path: Path, text: str) -> None:
    with path.open("w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())


def _link_or_copy(source: Path, dest: Path) -> None:
    try:
        os.link(source, dest)  # inputs never change once stored, so sharing them is safe
    except OSError:
        shutil.copyfile(source, dest)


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

    def save_job(
        self,
        job_id: str,
        spec: JobSpec,
        arrays: dict[str, np.ndarray] | None = None,
        record: dict | None = None,
        inputs_from: str | None = None,
    ) -> None:
        """Store the spec, the record and the inputs durably (fsync) before the job may be
        queued. inputs_from: another job whose stored inputs this one shares (hard links)."""
        staged = self._stage(job_id, spec, arrays, record)
        if inputs_from is not None:
            for role, path in self.input_paths(inputs_from).items():
                _link_or_copy(path, staged / "inputs" / f"{role}.npy")
        os.replace(staged, self.job_dir(job_id))
        shutil.rmtree(staged.parent, ignore_errors=True)

    def _stage(self, job_id: str, spec: JobSpec, arrays, record) -> Path:
        staged = self.staging_dir(job_id) / "job"
        (staged / "inputs").mkdir(parents=True, exist_ok=True)
        for role, array in (arrays or {}).items():
            with (staged / "inputs" / f"{role}.npy").open("wb") as f:
                np.save(f, array)
                f.flush()
                os.fsync(f.fileno())
        _write_synced(staged / "spec.json", spec.model_dump_json())
        _write_synced(staged / "record.json", json.dumps({"id": job_id, **(record or {})}))
        return staged

    def publish_outputs(self, job_id: str) -> None:
        """Make the outputs the worker wrote visible to the service (here they already are)."""

    def discard_outputs(self, job_id: str) -> None:
        """A failed job's partial outputs go: a job either has all its outputs or none."""
        shutil.rmtree(self.outputs_dir(job_id), ignore_errors=True)

    def delete_job(self, job_id: str) -> None:
        """Remove a job that was stored but could not be queued, so nothing is left of it."""
        shutil.rmtree(self.job_dir(job_id), ignore_errors=True)

    def output_file(self, job_id: str, name: str) -> Path | None:
        path = self.outputs_dir(job_id) / name
        return path if path.is_file() else None

    def save_final(self, job_id: str, state: str) -> None:
        """The job's end state, written once it ends, so the store alone can answer for it."""
        final = json.dumps({"state": state, "updated_at": datetime.now(UTC).isoformat()})
        path = self.job_dir(job_id) / "final.json"
        tmp = path.with_suffix(".tmp")
        _write_synced(tmp, final)
        os.replace(tmp, path)

    def load_final(self, job_id: str) -> dict | None:
        try:
            return json.loads((self.job_dir(job_id) / "final.json").read_text())
        except (FileNotFoundError, KeyError, json.JSONDecodeError):
            return None

    def load_record(self, job_id: str) -> dict | None:
        try:
            return json.loads((self.job_dir(job_id) / "record.json").read_text())
        except (FileNotFoundError, KeyError, json.JSONDecodeError):
            return None

    def job_ids(self) -> list[str]:
        """Every stored job, oldest first (by the record's created_at, then id)."""
        return [r["id"] for r in self.records()]

    def records(self) -> list[dict]:
        """Every stored job's record, oldest first (each record read once)."""
        records = [r for r in (self.load_record(p.name) for p in self._job_dirs()) if r]
        records.sort(key=lambda r: (r.get("created_at", ""), r["id"]))
        return records

    def _job_dirs(self) -> list[Path]:
        return [p for p in (self.root / "jobs").iterdir() if self.valid_id(p.name) and p.is_dir()]

    def load_spec(self, job_id: str) -> dict:
        return json.loads((self.job_dir(job_id) / "spec.json").read_text())

    def input_paths(self, job_id: str) -> dict[str, Path]:
        return {p.stem: p for p in sorted(self.inputs_dir(job_id).glob("*.npy"))}

    def list_outputs(self, job_id: str) -> list[str]:
        out = self.outputs_dir(job_id)
        if not out.is_dir():
            return []
        return sorted(p.name for p in out.iterdir() if p.is_file() and not p.name.startswith("."))
