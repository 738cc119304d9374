"""`recon serve`: the API and one worker; with no REDIS_URL, a private redis-server too."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from recon_io.store import default_root


def serve(host: str, port: int, data_dir: Path | None = None) -> int:
    import uvicorn

    from jobqueue.embedded import EmbeddedRedis
    from service.app import create_app
    from service.settings import Settings

    data_dir = (data_dir or default_root()).resolve()
    os.environ["RECON_DATA_DIR"] = str(data_dir)
    embedded = None
    redis_url = os.environ.get("REDIS_URL")
    if not redis_url:
        embedded = EmbeddedRedis(data_dir / "redis")
        try:
            embedded.start()
        except RuntimeError as exc:
            print(f"recon serve: {exc}", file=sys.stderr)
            return 2
        redis_url = embedded.url
        print(
            f"recon serve: REDIS_URL is not set; started a private redis-server on "
            f"127.0.0.1:{embedded.port} (append-only file in {embedded.data_dir})",
            flush=True,
        )
    env = {**os.environ, "REDIS_URL": redis_url, "RECON_DATA_DIR": str(data_dir)}
    # The API process never initialises JAX, so starting the worker from it is safe.
    worker = subprocess.Popen([sys.executable, "-m", "recon_cli.main", "worker"], env=env)
    try:
        app = create_app(Settings(redis_url=redis_url, data_dir=data_dir))
        print(f"recon serve: API on http://{host}:{port} (artifacts in {data_dir})", flush=True)
        uvicorn.run(app, host=host, port=port, log_level="warning")
    finally:
        worker.terminate()
        try:
            worker.wait(timeout=15)
        except subprocess.TimeoutExpired:
            worker.kill()
        if embedded is not None:
            embedded.stop()
    return 0
