"""``cobot serve`` and ``cobot worker`` as child processes: for benchmarks and tests that need
the real thing (HTTP over loopback, processes that can be killed).

Usage::

    with ServerProcess(data_dir) as server:       # a free loopback port, waits until healthy
        httpx.get(f"{server.url}/api/health")
    worker = WorkerProcess({"COBOT_REDIS_URL": ...}).start()
    worker.kill()                                 # SIGKILL: its run goes stale, another resumes it
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


class _CobotProcess:
    """A ``cobot`` subprocess (``self.process``, once started) that can be killed or stopped."""

    process: subprocess.Popen | None = None

    def kill(self) -> None:
        """SIGKILL: no shutdown handlers, no flushing (a worker's training process dies with it
        and its run's heartbeat goes stale)."""
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGKILL)
            self.process.wait(timeout=10)

    def stop(self) -> None:
        """SIGTERM, then SIGKILL after 20 s (a worker's runs in progress go back to the queue)."""
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.kill()


class ServerProcess(_CobotProcess):
    def __init__(self, data_dir: str | Path, env: dict[str, str] | None = None,
                 log_level: str = "warning") -> None:
        self.port = free_port()
        self.log_level = log_level
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = {**os.environ, "COBOT_DATA_DIR": str(data_dir), "COBOT_PORT": str(self.port),
                    "COBOT_HOST": "127.0.0.1", **(env or {})}
        self.process: subprocess.Popen | None = None
        self._log = tempfile.TemporaryFile()

    def start(self, timeout: float = 90.0) -> ServerProcess:
        """Start it and wait for ``/api/health``; RuntimeError (with its log) if it fails."""
        self.process = subprocess.Popen(
            [sys.executable, "-m", "server.cli", "serve", "--log-level", self.log_level],
            env=self.env, stdout=self._log, stderr=self._log)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"cobot serve exited during start-up:\n{self.log()[-2000:]}")
            try:
                if httpx.get(f"{self.url}/api/health", timeout=1.0).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        self.kill()
        raise RuntimeError(f"cobot serve did not become healthy in {timeout:.0f} s")

    def log(self) -> str:
        self._log.seek(0)
        return self._log.read().decode(errors="replace")

    def __enter__(self) -> ServerProcess:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


class WorkerProcess(_CobotProcess):
    """A ``cobot worker`` with ``env`` over this process's environment. Its ``pid`` is part of the
    ``worker_id`` of every run it trains."""

    def __init__(self, env: dict[str, str] | None = None) -> None:
        self.env = {**os.environ, **(env or {})}
        self.process: subprocess.Popen | None = None

    def start(self) -> WorkerProcess:
        self.process = subprocess.Popen(
            [sys.executable, "-m", "server.cli", "worker", "--log-level", "warning"], env=self.env)
        return self

    @property
    def pid(self) -> int:
        return self.process.pid
