"""`recon serve`: the API and its workers; with no REDIS_URL, a private redis-server too.

The workers are supervised: one that exits (recycled after its job or memory limit, or
crashed, or killed) is replaced within a second.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

from recon_io.store import default_root

WORKER_COMMAND = [sys.executable, "-m", "recon_cli.main", "worker"]


def api_command(port: int, host: str = "127.0.0.1") -> list[str]:
    """The API as its own uvicorn process (settings from the environment)."""
    return [
        sys.executable, "-m", "uvicorn", "--factory", "service.app:create_app",
        "--host", host, "--port", str(port), "--log-level", "warning",
    ]  # fmt: skip


class Supervisor:
    """Keeps `count` worker processes running until stopped."""

    def __init__(self, count: int, env: dict[str, str]) -> None:
        self.env = env
        self.workers = [self._start() for _ in range(count)]
        self.replaced = 0
        self.stopping = threading.Event()
        self.thread = threading.Thread(target=self._watch, daemon=True)
        self.thread.start()

    def _start(self) -> subprocess.Popen:
        return subprocess.Popen(WORKER_COMMAND, env=self.env)

    def _watch(self) -> None:
        while not self.stopping.wait(1.0):
            for i, worker in enumerate(self.workers):
                if worker.poll() is not None and not self.stopping.is_set():
                    print(
                        f"recon serve: worker {worker.pid} exited ({worker.returncode}); "
                        "starting another",
                        flush=True,
                    )
                    self.workers[i] = self._start()
                    self.replaced += 1

    def stop(self) -> None:
        self.stopping.set()
        self.thread.join(timeout=5)
        for worker in self.workers:
            worker.terminate()
        for worker in self.workers:
            try:
                worker.wait(timeout=15)
            except subprocess.TimeoutExpired:
                worker.kill()


def _exit_on_sigterm(signum: int, _frame) -> None:
    raise SystemExit(128 + signum)


def serve(host: str, port: int, data_dir: Path | None = None, workers: int = 1) -> int:
    import uvicorn

    # systemd and `docker stop` send SIGTERM. uvicorn shuts down on it and then re-raises it
    # to the handler that was there before: the default one would end this process before
    # the `finally` below stops the workers and the private redis-server. This one unwinds.
    signal.signal(signal.SIGTERM, _exit_on_sigterm)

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
    # The API process never initialises JAX, so starting the workers from it is safe.
    supervisor = Supervisor(workers, env)
    try:
        app = create_app(Settings(redis_url=redis_url, data_dir=data_dir))
        print(
            f"recon serve: API on http://{host}:{port}, dashboard at http://{host}:{port}/ "
            f"(artifacts in {data_dir})",
            flush=True,
        )
        uvicorn.run(app, host=host, port=port, log_level="warning")
    finally:
        supervisor.stop()
        if embedded is not None:
            embedded.stop()
    return 0
