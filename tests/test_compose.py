"""docker-compose.yml: what a multi-host deployment relies on (`docker compose config` is not
available on every machine that runs the suite; this reads the same file)."""

from __future__ import annotations

from pathlib import Path

import yaml

COMPOSE = yaml.safe_load((Path(__file__).resolve().parents[1] / "docker-compose.yml").read_text())


def test_redis_keeps_jobs_across_restarts_and_never_evicts() -> None:
    command = COMPOSE["services"]["redis"]["command"]
    assert command[command.index("--appendonly") + 1] == "yes"
    assert command[command.index("--maxmemory-policy") + 1] == "noeviction"
    assert "redis-data:/data" in COMPOSE["services"]["redis"]["volumes"]


def test_api_and_workers_share_redis_and_the_artifact_store() -> None:
    api, worker = COMPOSE["services"]["api"], COMPOSE["services"]["worker"]
    for service in (api, worker):
        assert service["environment"]["REDIS_URL"] == "redis://redis:6379/0"
        assert service["environment"]["RECON_DATA_DIR"] == "/data"
        assert "artifacts:/data" in service["volumes"]
    assert worker["deploy"]["replicas"] >= 2
    assert worker["restart"] == "unless-stopped"
    assert set(COMPOSE["volumes"]) == {"redis-data", "artifacts"}


def test_prometheus_scrapes_the_api_behind_a_profile() -> None:
    prometheus = COMPOSE["services"]["prometheus"]
    assert prometheus["profiles"] == ["monitoring"]  # not started by a plain `up`
    config_path = prometheus["volumes"][0].split(":")[0]
    config = yaml.safe_load((Path(__file__).resolve().parents[1] / config_path).read_text())
    job = config["scrape_configs"][0]
    assert job["metrics_path"] == "/metrics" and job["static_configs"][0]["targets"] == ["api:8000"]
