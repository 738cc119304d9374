"""Schemathesis against the OpenAPI schema: no generated request gets a 5xx."""

from __future__ import annotations

from pathlib import Path

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from redis import Redis

from service.app import create_app
from service.settings import Settings


@pytest.fixture(scope="module")
def api_schema(redis_url: str, tmp_path_factory: pytest.TempPathFactory):
    url = f"{redis_url.rsplit('/', 1)[0]}/2"
    Redis.from_url(url).flushdb()
    data_dir: Path = tmp_path_factory.mktemp("fuzz-store")
    app = create_app(Settings(redis_url=url, data_dir=data_dir))
    return schemathesis.openapi.from_asgi("/openapi.json", app)


def test_no_generated_request_gets_a_5xx(api_schema) -> None:
    operations = [result.ok() for result in api_schema.get_all_operations()]
    assert len(operations) >= 8  # every route is fuzzed, not none
    calls = [_fuzz(operation) for operation in operations]
    assert min(calls) >= 1 and sum(calls) >= 5 * len(operations), calls


def _fuzz(operation) -> int:
    """Run the generated requests for one operation; how many were sent."""
    sent = [0]

    @given(case=operation.as_strategy())
    @settings(
        max_examples=25,
        deadline=None,
        database=None,
        derandomize=True,  # the same requests on every run: a failure here reproduces
        suppress_health_check=list(HealthCheck),
    )
    def call(case) -> None:
        sent[0] += 1
        response = case.call()
        assert response.status_code < 500, (operation.label, response.text)

    call()
    return sent[0]
