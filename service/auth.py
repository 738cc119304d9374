"""Bearer API keys and a per-key rate limit.

Keys live hashed in a file (RECON_API_KEYS_FILE), one `name sha256-hex` per line; `recon keys
add NAME` makes a key, prints it once and appends its hash. A presented key is hashed and
compared with every stored hash in constant time. With no file configured the service is open
(one owner, "anonymous"), as on a lab's own machine.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
import time
from pathlib import Path

from redis import Redis

from service.problems import Problem

ANONYMOUS = "anonymous"


def hash_key(key: str) -> str:
    return hashlib.sha256(key.encode()).hexdigest()


def load_keys(path: Path | None) -> dict[str, str] | None:
    """{hash: owner name}, or None when no keys file is configured."""
    if path is None:
        return None
    keys = {}
    for line in Path(path).read_text().splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            name, digest = line.split()
            keys[digest] = name
    return keys


def add_key(path: Path, name: str) -> str:
    """A new random key for `name`; only its hash is written."""
    key = secrets.token_urlsafe(32)
    with Path(path).open("a") as f:
        f.write(f"{name} {hash_key(key)}\n")
    return key


def owner_of(authorization: str | None, keys: dict[str, str] | None) -> str:
    if keys is None:
        return ANONYMOUS
    if not authorization or not authorization.startswith("Bearer "):
        raise Problem(
            401,
            "this service needs an API key: send 'Authorization: Bearer <key>'.",
            headers={"WWW-Authenticate": "Bearer"},
        )
    presented = hash_key(authorization.removeprefix("Bearer ").strip())
    owner = None
    for digest, name in keys.items():  # every hash compared, so timing says nothing
        if hmac.compare_digest(presented, digest):
            owner = name
    if owner is None:
        raise Problem(
            401,
            "the API key is not valid.",
            headers={"WWW-Authenticate": 'Bearer error="invalid_token"'},
        )
    return owner


def check_rate(redis: Redis, owner: str, per_minute: int) -> None:
    """A fixed one-minute window per owner; 0 turns the limit off."""
    if per_minute <= 0:
        return
    now = time.time()
    window = int(now // 60)
    key = f"recon:rate:{owner}:{window}"
    count = redis.incr(key)
    if count == 1:
        redis.expire(key, 120)
    if count > per_minute:
        retry = max(1, int(60 - now % 60 + 0.999))
        raise Problem(
            429,
            f"more than {per_minute} requests in a minute from this key; retry after {retry} s.",
            headers={"Retry-After": str(retry)},
        )
