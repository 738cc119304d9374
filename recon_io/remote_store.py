"""The artifact store on object storage (S3-compatible, or any fsspec filesystem), so that
workers on other hosts need only REDIS_URL and the store's URL.

The layout under the URL is the local store's (jobs/<id>/spec.json, record.json, inputs/,
outputs/, final.json). Each machine keeps a local cache (its RECON_DATA_DIR): the API stages
uploads there and serves downloads from it, a worker fetches a job's inputs into it and
writes the outputs there before publishing them. Every object is written whole (a PUT), and a
job's record.json goes last, so a listing never sees half a job.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import fsspec

from api_schemas import JobSpec
from recon_io.store import JobStore


class RemoteJobStore(JobStore):
    def __init__(self, url: str, root: str | Path | None = None, options: dict | None = None):
        super().__init__(root)
        self.fs, base = fsspec.core.url_to_fs(url, **(options or {}))
        self.base = base.rstrip("/")
        self.url = url

    def _remote(self, job_id: str, *parts: str) -> str:
        if not self.valid_id(job_id):
            raise KeyError(job_id)
        return "/".join([self.base, "jobs", job_id, *parts])

    def _cache(self, job_id: str) -> Path:
        return self.job_dir(job_id)  # the local layout doubles as the cache

    def _put(self, local: Path, remote: str) -> None:
        self.fs.makedirs(remote.rsplit("/", 1)[0], exist_ok=True)
        self.fs.put_file(str(local), remote)

    def _get(self, remote: str, local: Path) -> None:
        local.parent.mkdir(parents=True, exist_ok=True)
        tmp = local.with_name(f".{local.name}.part")
        self.fs.get_file(remote, str(tmp))
        os.replace(tmp, local)

    def save_job(self, job_id, spec: JobSpec, arrays=None, record=None, inputs_from=None) -> None:
        staged = self._stage(job_id, spec, arrays, record)
        try:
            for path in sorted((staged / "inputs").iterdir()):
                self._put(path, self._remote(job_id, "inputs", path.name))
            if inputs_from is not None:
                for name in self._names(inputs_from, "inputs"):
                    target = self._remote(job_id, "inputs", name)
                    self.fs.makedirs(target.rsplit("/", 1)[0], exist_ok=True)
                    self.fs.copy(self._remote(inputs_from, "inputs", name), target)
            self._put(staged / "spec.json", self._remote(job_id, "spec.json"))
            self._put(staged / "record.json", self._remote(job_id, "record.json"))
        finally:
            shutil.rmtree(staged.parent, ignore_errors=True)

    def _remove(self, remote: str) -> None:
        if self.fs.exists(remote):
            self.fs.rm(remote, recursive=True)

    def discard_outputs(self, job_id: str) -> None:
        self._remove(self._remote(job_id, "outputs"))
        super().discard_outputs(job_id)

    def delete_job(self, job_id: str) -> None:
        self._remove(self._remote(job_id))
        super().delete_job(job_id)

    def _json(self, job_id: str, name: str) -> dict | None:
        try:
            return json.loads(self.fs.cat_file(self._remote(job_id, name)))
        except (FileNotFoundError, KeyError, json.JSONDecodeError):
            return None

    def load_spec(self, job_id: str) -> dict:
        spec = self._json(job_id, "spec.json")
        if spec is None:
            raise FileNotFoundError(self._remote(job_id, "spec.json"))
        return spec

    def load_record(self, job_id: str) -> dict | None:
        return self._json(job_id, "record.json")

    def load_final(self, job_id: str) -> dict | None:
        return self._json(job_id, "final.json")

    def save_final(self, job_id: str, state: str) -> None:
        from datetime import UTC, datetime

        body = json.dumps({"state": state, "updated_at": datetime.now(UTC).isoformat()})
        self.fs.pipe_file(self._remote(job_id, "final.json"), body.encode())

    def _ls(self, path: str) -> list[str]:
        # listings are cached by fsspec filesystems (s3fs); other machines change the store
        self.fs.invalidate_cache(path)
        return self.fs.ls(path, detail=False)

    def _names(self, job_id: str, folder: str) -> list[str]:
        try:
            entries = self._ls(self._remote(job_id, folder))
        except FileNotFoundError:
            return []
        names = [e.rstrip("/").rsplit("/", 1)[-1] for e in entries]
        return sorted(n for n in names if n and not n.startswith("."))

    def _job_dirs(self) -> list[Path]:
        try:
            entries = self._ls(f"{self.base}/jobs")
        except FileNotFoundError:
            return []
        names = [e.rstrip("/").rsplit("/", 1)[-1] for e in entries]
        return [Path(n) for n in names if self.valid_id(n)]

    def input_paths(self, job_id: str) -> dict[str, Path]:
        local = self._cache(job_id) / "inputs"
        paths = {}
        for name in self._names(job_id, "inputs"):
            path = local / name
            if not path.is_file():
                self._get(self._remote(job_id, "inputs", name), path)
            paths[Path(name).stem] = path
        return paths

    def list_outputs(self, job_id: str) -> list[str]:
        return self._names(job_id, "outputs")

    def publish_outputs(self, job_id: str) -> None:
        files = [p for p in self.outputs_dir(job_id).iterdir() if not p.name.startswith(".")]
        # report.json last: once it is there, the rest is
        for path in sorted(files, key=lambda p: (p.name == "report.json", p.name)):
            self._put(path, self._remote(job_id, "outputs", path.name))

    def output_file(self, job_id: str, name: str) -> Path | None:
        path = self.outputs_dir(job_id) / name
        if path.is_file():
            return path
        if name not in self.list_outputs(job_id):
            return None
        self._get(self._remote(job_id, "outputs", name), path)
        return path
