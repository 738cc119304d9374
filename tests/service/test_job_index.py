"""GET /v1/jobs from the Redis job index gives exactly what reading every stored record gives:
the same jobs in the same order, under every filter and page size, and again after the index is
rebuilt from the store."""

from __future__ import annotations

import json
import time
from itertools import product
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from redis import Redis

from jobqueue.job_index import STATE_OF, JobIndex
from scenes import simulate_coded_exposure, simulate_structured_light
from service.app import create_app
from service.auth import add_key
from service.settings import Settings
from tests.service.uploads import capture_files

DB = 12
CAPTURES = {
    "structured_light": (
        {"model": {"system": "structured_light", "method": "ls"}},
        {
            k: v
            for k, v in simulate_structured_light(depth=8, height=4, width=4, patterns=4).items()
            if k in ("measurements", "patterns")
        },
    ),
    "coded_exposure": (
        {"model": {"system": "coded_exposure"}},
        {
            k: v
            for k, v in simulate_coded_exposure(
                snapshots=1, frames_per_snapshot=2, height=8, width=8
            ).items()
            if k in ("measurements", "mask")
        },
    ),
}


@pytest.fixture()
def setup(redis_url: str, tmp_path: Path):
    url = redis_url.rsplit("/", 1)[0] + f"/{DB}"
    redis = Redis.from_url(url)
    redis.flushdb()
    keys = tmp_path / "keys"
    alice, bob = add_key(keys, "alice"), add_key(keys, "bob")
    settings = Settings(redis_url=url, data_dir=tmp_path / "store", api_keys_file=keys)
    return redis, settings, {"alice": alice, "bob": bob}


def _submit(client, system: str, tags: list[str], key: str) -> str:
    spec, capture = CAPTURES[system]
    response = client.post(
        "/v1/jobs",
        data={"spec": json.dumps(spec), "tags": ",".join(tags)},
        files=capture_files(capture),
        headers={"Authorization": f"Bearer {key}"},
    )
    assert response.status_code == 202, response.text
    return response.json()["id"]


def _all_pages(client, key: str, limit: int, **filters) -> list[str]:
    params = {"limit": limit, **filters}
    seen: list[str] = []
    while True:
        page = client.get(
            "/v1/jobs", params=params, headers={"Authorization": f"Bearer {key}"}
        ).json()
        seen += [j["id"] for j in page["jobs"]]
        if not page["next_page_token"]:
            return seen
        params["page_token"] = page["next_page_token"]


FILTERS = [
    {},
    {"tag": "run-a"},
    {"tag": "x"},
    {"system": "coded_exposure"},
    {"tag": "run-a", "system": "structured_light"},
    {"state": "QUEUED"},
    {"state": "CANCELED"},
    {"state": "RUNNING"},
    {"tag": "x", "state": "CANCELED"},
    {"system": "structured_light", "state": "QUEUED"},
]


def _listings(client, keys) -> dict:
    return {
        (owner, limit, json.dumps(f, sort_keys=True)): _all_pages(client, key, limit, **f)
        for (owner, key), limit, f in product(keys.items(), (1, 3, 50), FILTERS)
    }


def test_the_index_lists_exactly_what_the_store_scan_does(setup) -> None:
    redis, settings, keys = setup
    app = create_app(settings)
    with TestClient(app) as client:  # the lifespan builds the index
        deadline = time.monotonic() + 30
        while not JobIndex(redis).ready():
            assert time.monotonic() < deadline, "the index was never built"
            time.sleep(0.05)
        made = []
        for i in range(9):
            owner = "alice" if i % 3 else "bob"
            system = "coded_exposure" if i % 2 else "structured_light"
            tags = ["run-a"] if i % 3 == 0 else ["run-b", "x"]
            made.append(_submit(client, system, tags, keys[owner]))
        for job_id in made[1::4]:  # some canceled: their final state moves in the index
            owner = next(o for o, k in keys.items() if _owns(client, job_id, k))
            headers = {"Authorization": f"Bearer {keys[owner]}"}
            assert client.post(f"/v1/jobs/{job_id}/cancel", headers=headers).status_code == 202
        indexed = _listings(client, keys)
        assert redis.hget(STATE_OF, made[1]) == b"CANCELED"
        # the store scan, with the index gone (as while one is being rebuilt)
        redis.delete("recon:index:ready")
        scanned = _listings(client, keys)
        assert indexed == scanned
        assert any(len(v) > 1 for v in indexed.values())  # the comparison has content
        alice_all = indexed[("alice", 50, "{}")]
        assert len(alice_all) == 6 and len(indexed[("bob", 50, "{}")]) == 3
        # rebuilt from the store alone (Redis emptied of the index): the same again
        for key in redis.scan_iter(match="recon:index:*"):
            redis.delete(key)
        rebuilt = JobIndex(redis).rebuild(app_store_records(settings), _final(settings))
        assert rebuilt == 9
        assert _listings(client, keys) == indexed


def _owns(client, job_id: str, key: str) -> bool:
    response = client.get(f"/v1/jobs/{job_id}", headers={"Authorization": f"Bearer {key}"})
    return response.status_code == 200


def app_store_records(settings: Settings) -> list[dict]:
    from recon_io.stores import open_store

    return open_store(settings.data_dir).records()


def _final(settings: Settings):
    from recon_io.stores import open_store

    store = open_store(settings.data_dir)
    return lambda job_id: (store.load_final(job_id) or {}).get("state")


def test_a_final_state_is_never_undone_by_a_late_start(setup) -> None:
    redis, _, _ = setup
    index = JobIndex(redis)
    record = {"id": "a" * 32, "owner": "o", "tags": [], "system": "p2c2", "created_at": ""}
    index.add(record)
    index.set_state(record["id"], "RUNNING")
    index.set_state(record["id"], "CANCELED")
    index.set_state(record["id"], "RUNNING")  # a worker that picked it up too late
    assert redis.hget(STATE_OF, record["id"]) == b"CANCELED"
    counts = index.counts(["p2c2"], ["RUNNING", "CANCELED"])
    assert counts == {("RUNNING", "p2c2"): 0, ("CANCELED", "p2c2"): 1}
    index.set_state("b" * 32, "COMPLETE")  # a job the index does not hold: left alone
    assert redis.hget(STATE_OF, "b" * 32) is None
