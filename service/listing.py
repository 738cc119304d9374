"""GET /v1/jobs: the store's records, newest first, filtered, in pages with an opaque token."""

from __future__ import annotations

import base64
import json

from service.problems import Problem

MAX_PAGE = 200


def encode_token(record: dict) -> str:
    raw = json.dumps([record.get("created_at", ""), record["id"]]).encode()
    return base64.urlsafe_b64encode(raw).decode().rstrip("=")


def decode_token(token: str) -> tuple[str, str]:
    try:
        padded = token + "=" * (-len(token) % 4)
        created_at, job_id = json.loads(base64.urlsafe_b64decode(padded.encode()))
        return str(created_at), str(job_id)
    except (ValueError, TypeError):
        raise Problem(
            422, "page_token is not one this service gave out; start again without it."
        ) from None


def newest_first(records: list[dict]) -> list[dict]:
    return sorted(records, key=lambda r: (r.get("created_at", ""), r["id"]), reverse=True)


def after_token(records: list[dict], token: str | None) -> list[dict]:
    if token is None:
        return records
    last = decode_token(token)
    return [r for r in records if (r.get("created_at", ""), r["id"]) < last]
