"""What a submission is made of: its documented bodies, tags, uploads, the job record."""

from __future__ import annotations

import hashlib
import json
import re
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from starlette.datastructures import UploadFile

from api_schemas import InputProblem, JobSpec, load_json
from api_schemas.inputs import check_inputs, check_result_size, check_role_names
from recon_io import read_inputs

# The bodies these routes read themselves, described for clients and for the schema fuzzing.
SUBMIT_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["spec"],
                    "properties": {
                        "spec": {"type": "string", "description": "the job spec, JSON"},
                        "tags": {"type": "string", "description": "JSON list or a,b,c"},
                    },
                    "additionalProperties": {
                        "type": "string",
                        "format": "binary",
                        "description": "one file part per input role",
                    },
                }
            }
        },
    }
}
REPROCESS_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "application/json": {
                "schema": {
                    "type": "object",
                    "required": ["spec"],
                    "properties": {
                        "spec": {"type": "object"},
                        "tags": {"type": "array", "items": {"type": "string"}},
                    },
                }
            }
        },
    }
}
TAG = re.compile(r"^[A-Za-z0-9_.:-]{1,64}$")
MAX_TAGS = 16
IDEMPOTENCY_TTL_S = 24 * 3600


def parse_tags(raw: str | None) -> list[str]:
    """A JSON list of strings, or comma-separated; each tag letters, digits and _.:- only."""
    if raw is None or raw.strip() == "":
        return []
    tags = load_json(raw, "tags") if raw.lstrip().startswith("[") else raw.split(",")
    return check_tags(tags)


def check_tags(tags: object) -> list[str]:
    if not isinstance(tags, list) or not all(isinstance(t, str) for t in tags):
        raise InputProblem('tags must be a list of strings, e.g. ["run-3", "lab:a"].')
    tags = [t.strip() for t in tags]
    bad = next((t for t in tags if not TAG.match(t)), None)
    if bad is not None:
        raise InputProblem(
            f"tag {bad[:80]!r} is not allowed; a tag is 1-64 letters, digits or _ . : -."
        )
    if len(tags) > MAX_TAGS:
        raise InputProblem(f"{len(tags)} tags; at most {MAX_TAGS} per job.")
    return sorted(set(tags))


def validate_uploads(spec: JobSpec, uploads: dict[str, Path], max_elements: int) -> dict:
    check_role_names(spec, list(uploads))
    # the spec's `inputs` (key, axes) applied here: the stored arrays are canonical
    arrays: dict[str, np.ndarray] = read_inputs(spec, uploads, max_elements=max_elements)
    check_result_size(check_inputs(spec, arrays), max_elements)
    return arrays


async def save_upload(upload: UploadFile, dest: Path) -> str:
    """Write the part to a server-named file; its sha256 (for Idempotency-Key)."""
    digest = hashlib.sha256()
    with dest.open("wb") as f:
        while chunk := await upload.read(1 << 20):
            f.write(chunk)
            digest.update(chunk)
    return digest.hexdigest()


def now() -> str:
    return datetime.now(UTC).isoformat()


def new_record(
    owner: str,
    tags: list[str],
    spec: JobSpec,
    inputs_sha256: dict[str, str],
    parent: str | None = None,
) -> dict:
    """inputs_sha256: each role's upload as it came (a reprocess: its parent's)."""
    record = {
        "owner": owner,
        "tags": tags,
        "system": spec.system,
        "created_at": now(),
        "inputs_sha256": inputs_sha256,
    }
    return record if parent is None else {**record, "parent": parent}


def fingerprint(spec: JobSpec, tags: list[str], digests: dict[str, str]) -> str:
    """What makes two submissions the same request (for Idempotency-Key)."""
    body = json.dumps([spec.model_dump(mode="json"), tags, digests], sort_keys=True)
    return hashlib.sha256(body.encode()).hexdigest()
