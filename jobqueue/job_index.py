"""The job index in Redis: sorted sets of job ids by owner, tag, system and state, scored by
creation time, so GET /v1/jobs reads one page of ids instead of every stored record.

The store stays the source of truth: the API rebuilds the index from it on start, and every
page is confirmed against the job's live status. States are kept coarsely (QUEUED when queued,
RUNNING when a worker starts, the final state when it ends): a state filter takes the index's
candidates and confirms each.
"""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator
from datetime import datetime

from redis import Redis

PREFIX = "recon:index"
READY = f"{PREFIX}:ready"
STATE_OF = f"{PREFIX}:state-of"  # hash: job id -> its indexed state
OWNER_OF = f"{PREFIX}:owner-of"  # hash: job id -> its owner
REBUILDING, REBUILD_LOCK_S = f"{PREFIX}:rebuilding", 600
TERMINAL = ("COMPLETE", "EXECUTOR_ERROR", "SYSTEM_ERROR", "CANCELED")
BATCH, FIRST_BATCH = 500, 64
TMP_TTL_S = 60  # a listing's intersection of filters, should its request die mid-way


def score(created_at: str) -> int:
    """Microseconds since the epoch: exact in a Redis score (below 2^53)."""
    if not created_at:
        return 0
    return int(datetime.fromisoformat(created_at).timestamp() * 1_000_000)


def _owner_key(owner: str) -> str:
    return f"{PREFIX}:owner:{owner}"


def _tag_key(owner: str, tag: str) -> str:
    return f"{PREFIX}:tag:{owner}:{tag}"


def _system_key(owner: str, system: str) -> str:
    return f"{PREFIX}:system:{owner}:{system}"


def _state_key(state: str) -> str:
    return f"{PREFIX}:state:{state}"


def _owner_state_key(owner: str, state: str) -> str:
    return f"{PREFIX}:owner-state:{owner}:{state}"


def _all_system_key(system: str) -> str:
    return f"{PREFIX}:all-system:{system}"


class JobIndex:
    def __init__(self, redis: Redis) -> None:
        self.redis = redis

    def ready(self) -> bool:
        return bool(self.redis.exists(READY))

    def add(self, record: dict, state: str = "QUEUED", pipe=None) -> None:
        """Index a stored job (its record) in the given state."""
        r = pipe if pipe is not None else self.redis.pipeline(transaction=False)
        job_id, owner = record["id"], record.get("owner", "anonymous")
        member = {job_id: score(record.get("created_at", ""))}
        r.zadd(_owner_key(owner), member)
        for tag in record.get("tags", []):
            r.zadd(_tag_key(owner, tag), member)
        system = record.get("system", "unknown")
        r.zadd(_system_key(owner, system), member)
        r.zadd(_all_system_key(system), member)
        r.zadd(_state_key(state), member)
        r.zadd(_owner_state_key(owner, state), member)
        r.hset(STATE_OF, job_id, state)
        r.hset(OWNER_OF, job_id, owner)
        if pipe is None:
            r.execute()

    def set_state(self, job_id: str, state: str) -> None:
        """Move an indexed job to `state` (a job the index does not hold is left alone)."""
        before = self.redis.hget(STATE_OF, job_id)
        if before is None:
            return
        before = before.decode()
        if before == state or (before in TERMINAL and state not in TERMINAL):
            return  # a final state is never undone by a late start
        created = self.redis.zscore(_state_key(before), job_id) or 0
        owner = (self.redis.hget(OWNER_OF, job_id) or b"anonymous").decode()
        pipe = self.redis.pipeline()
        pipe.zrem(_state_key(before), job_id)
        pipe.zrem(_owner_state_key(owner, before), job_id)
        pipe.zadd(_state_key(state), {job_id: created})
        pipe.zadd(_owner_state_key(owner, state), {job_id: created})
        pipe.hset(STATE_OF, job_id, state)
        pipe.execute()

    def requeued(self, record: dict) -> None:
        """A stored job queued again (the API's reconcile): QUEUED, indexed if it was not."""
        if self.redis.hexists(STATE_OF, record["id"]):
            self.set_state(record["id"], "QUEUED")
        else:
            self.add(record)

    def try_rebuild(self, records: Callable[[], list[dict]], final_state) -> int | None:
        """rebuild, unless another process is rebuilding now (None then)."""
        if not self.redis.set(REBUILDING, 1, nx=True, ex=REBUILD_LOCK_S):
            return None
        try:
            return self.rebuild(records(), final_state)
        finally:
            self.redis.delete(REBUILDING)

    def final_saver(self, save_final: Callable[[str, str], None]) -> Callable[[str, str], None]:
        """store.save_final that also moves the job to its final state here."""

        def save(job_id: str, state: str) -> None:
            save_final(job_id, state)
            self.set_state(job_id, state)

        return save

    def rebuild(self, records: list[dict], final_state: Callable[[str], str | None]) -> int:
        """Drop the index and build it anew from the store's records; the number indexed."""
        for key in self.redis.scan_iter(match=f"{PREFIX}:*", count=1000):
            if key.decode() != REBUILDING:
                self.redis.delete(key)
        pipe = self.redis.pipeline(transaction=False)
        for n, record in enumerate(records, 1):
            self.add(record, final_state(record["id"]) or "QUEUED", pipe)
            if n % BATCH == 0:
                pipe.execute()
        pipe.set(READY, len(records))
        pipe.execute()
        return len(records)

    def newest_first(
        self,
        owner: str,
        system: str | None = None,
        tag: str | None = None,
        state: str | None = None,
        before: tuple[str, str] | None = None,
    ) -> Iterator[str]:
        """Ids of the owner's jobs matching the filters, newest first (created_at, then id,
        descending), strictly after the page token's (created_at, id) when one is given. A
        state filter yields the index's candidates (see the module's note)."""
        sets = [
            *([_tag_key(owner, tag)] if tag is not None else []),
            *([_system_key(owner, system)] if system is not None else []),
            # a final state is exact in the index: it has its own set
            *([_owner_state_key(owner, state)] if state in TERMINAL else []),
        ]
        if len(sets) > 1:  # several filters: their intersection, made once for this listing
            key = f"{PREFIX}:tmp:{uuid.uuid4().hex}"
            self.redis.zinterstore(key, sets, aggregate="MAX")
            self.redis.expire(key, TMP_TTL_S)
            try:
                yield from self._walk(key, before, state)
            finally:
                self.redis.delete(key)
            return
        yield from self._walk(sets[0] if sets else _owner_key(owner), before, state)

    def _walk(self, key: str, before: tuple[str, str] | None, state: str | None) -> Iterator[str]:
        top: int | str = "+inf" if before is None else score(before[0])
        start, size = 0, FIRST_BATCH  # a page needs few ids; a sparse filter, more
        while True:
            batch = self.redis.zrevrangebyscore(
                key, top, "-inf", start=start, num=size, withscores=True
            )
            if not batch:
                return
            start += len(batch)
            ids = [member.decode() for member, _ in batch]
            keep = self._in_state(ids, state)
            for (_, at), job_id, ok in zip(batch, ids, keep, strict=True):
                if before is not None and int(at) == score(before[0]) and job_id >= before[1]:
                    continue
                if ok:
                    yield job_id
            if len(batch) < size:
                return
            size = min(2 * size, BATCH)

    def _in_state(self, ids: list[str], state: str | None) -> list[bool]:
        """Which ids the index holds in `state` (any unfinished state for an unfinished one:
        QUEUED, INITIALIZING, RUNNING and CANCELING are told apart by the live status)."""
        if state is None or not ids:
            return [True] * len(ids)
        states = [s.decode() if s else None for s in self.redis.hmget(STATE_OF, ids)]
        if state in TERMINAL:
            return [s == state for s in states]
        return [s is not None and s not in TERMINAL for s in states]

    def counts(self, systems: list[str], states: list[str]) -> dict[tuple[str, str], int]:
        """Jobs per (indexed state, system), every owner's."""
        pipe = self.redis.pipeline(transaction=False)
        pairs = [(state, system) for state in states for system in systems]
        for state, system in pairs:
            pipe.zintercard(2, [_state_key(state), _all_system_key(system)])
        return dict(zip(pairs, (int(n) for n in pipe.execute()), strict=True))
