"""Fixtures of the learner's tests: synthetic hover frames, and one model trained once per
session; private Redis and PostgreSQL servers to restart and kill."""

from __future__ import annotations

import os
import pwd
import shutil
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import pytest
import torch

from server.process import free_port
from workers import synthetic

# The CI and development machines have two cores shared with other test runs.
torch.set_num_threads(2)


@pytest.fixture(scope="session")
def hover():
    """(frame, object mask): the synthetic table with the object at the frame centre."""
    return synthetic.hover_frame(seed=0)


# -- private Redis and PostgreSQL servers, to restart and kill (tests/workers/test_service_restarts.py)
#
# The machine's shared Redis (6379) and PostgreSQL (5432) serve CI and other tests: never restart
# them. These run on a free port of their own, in a temporary directory, and go away afterwards.

class RedisServer:
    """``redis-server`` on a free loopback port with no persistence: a restart empties it (the
    worst case; the compose file's Redis keeps an append-only file)."""

    def __init__(self, binary: str, directory: Path) -> None:
        self.binary, self.directory = binary, directory
        self.port = free_port()
        self.url = f"redis://127.0.0.1:{self.port}/0"
        self.process: subprocess.Popen | None = None
        self._log = open(directory / "redis.log", "ab")

    def start(self, timeout: float = 20.0) -> RedisServer:
        import redis

        self.process = subprocess.Popen(
            [self.binary, "--port", str(self.port), "--bind", "127.0.0.1", "--save", "",
             "--appendonly", "no", "--dir", str(self.directory)],
            stdout=self._log, stderr=subprocess.STDOUT)
        client = redis.Redis(port=self.port, socket_connect_timeout=1)
        deadline = time.monotonic() + timeout
        while True:
            try:
                client.ping()
                return self
            except redis.RedisError as exc:
                if self.process.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"redis-server did not start:\n{self.log()[-2000:]}") from exc
                time.sleep(0.05)
            finally:
                client.close()

    def kill(self) -> None:
        """SIGKILL: whatever was queued is gone."""
        if self.process is not None and self.process.poll() is None:
            self.process.kill()
            self.process.wait(10)

    def log(self) -> str:
        return (self.directory / "redis.log").read_text(errors="replace")


@pytest.fixture
def private_redis(tmp_path):
    """A started :class:`RedisServer` of this test's own (``.url``, ``.kill()``, ``.start()``)."""
    binary = shutil.which("redis-server") or "/usr/bin/redis-server"
    if not os.access(binary, os.X_OK):
        pytest.skip("redis-server is not installed (apt-get install redis-server)")
    directory = tmp_path / "redis"
    directory.mkdir()
    server = RedisServer(binary, directory).start()
    yield server
    server.kill()
    server._log.close()


def _postgres_bin() -> Path | None:
    initdb = shutil.which("initdb")
    candidates = [Path(initdb).resolve().parent] if initdb else []
    candidates += sorted(Path("/usr/lib/postgresql").glob("*/bin"), reverse=True)
    return next((c for c in candidates if all((c / b).exists() for b in ("initdb", "pg_ctl", "postgres"))),
                None)


class PostgresServer:
    """A PostgreSQL cluster of its own (``initdb`` in a temporary directory) on a free loopback
    port, run as the ``postgres`` user when we are root (postgres refuses root). ``restart()``,
    ``stop()`` / ``start()``; ``kill()`` is a crash (SIGKILL of the postmaster: its backends drop
    their connections, and the next start replays the WAL)."""

    def __init__(self, bindir: Path, directory: Path, as_user: list[str]) -> None:
        self.bindir, self.directory, self.as_user = bindir, directory, as_user
        self.data = directory / "data"
        self.port = free_port()
        self.url = f"postgresql+psycopg://postgres@127.0.0.1:{self.port}/cobot"

    def _run(self, *command: str, timeout: float = 120.0) -> None:
        result = subprocess.run([*self.as_user, *command], capture_output=True, text=True, timeout=timeout)
        if result.returncode != 0:
            raise RuntimeError(f"{' '.join(command)} failed ({result.returncode}):\n{result.stdout}"
                               f"\n{result.stderr}\n{self.log()[-2000:]}")

    def init(self) -> PostgresServer:
        self._run(str(self.bindir / "initdb"), "-D", str(self.data), "-A", "trust", "-U", "postgres",
                  "-E", "UTF8", "--no-sync")
        with open(self.data / "postgresql.conf", "a") as conf:
            conf.write(f"\nport = {self.port}\nlisten_addresses = '127.0.0.1'\n"
                       f"unix_socket_directories = '{self.directory}'\n")
        self.start()
        from sqlalchemy import create_engine, text

        admin = create_engine(self.url.rsplit("/", 1)[0] + "/postgres", isolation_level="AUTOCOMMIT")
        with admin.connect() as connection:
            connection.execute(text("CREATE DATABASE cobot"))
        admin.dispose()
        return self

    def _pg_ctl(self, *args: str) -> None:
        self._run(str(self.bindir / "pg_ctl"), "-D", str(self.data), "-l",
                  str(self.directory / "postgres.log"),
                  "-w", "-t", "60", *args)

    def start(self, timeout: float = 30.0) -> None:
        """Start it and wait until it accepts connections (after :meth:`kill`, until the killed
        postmaster's lock on the data directory is gone)."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                return self._pg_ctl("start")
            except RuntimeError as exc:
                if "lock file" not in str(exc) or time.monotonic() > deadline:
                    raise
                time.sleep(0.2)

    def kill(self) -> None:
        """SIGKILL the postmaster, as the OOM killer would."""
        os.kill(int((self.data / "postmaster.pid").read_text().split()[0]), signal.SIGKILL)

    def stop(self, mode: str = "fast") -> None:
        """``fast``: sessions are ended, a checkpoint written; ``immediate``: all processes quit
        at once (a crash, for the data)."""
        self._pg_ctl("-m", mode, "stop")

    def restart(self, mode: str = "fast") -> None:
        self._pg_ctl("-m", mode, "restart")

    def running(self) -> bool:
        return (self.data / "postmaster.pid").exists()

    def log(self) -> str:
        path = self.directory / "postgres.log"
        return path.read_text(errors="replace") if path.exists() else ""


@pytest.fixture
def private_postgres():
    """A started :class:`PostgresServer` of this test's own, with an empty database ``cobot``
    (``.url``); removed afterwards."""
    bindir = _postgres_bin()
    if bindir is None:
        pytest.skip("PostgreSQL's initdb / pg_ctl / postgres are not installed")
    as_user: list[str] = []
    if os.geteuid() == 0:  # postgres will not run as root: as the postgres user, then
        try:
            account = pwd.getpwnam("postgres")
        except KeyError:
            pytest.skip("running as root and there is no 'postgres' user to run PostgreSQL as")
        runuser = shutil.which("runuser")
        if runuser is None:
            pytest.skip("running as root and runuser is missing to run PostgreSQL as 'postgres'")
        as_user = [runuser, "-u", "postgres", "--"]
    directory = Path(tempfile.mkdtemp(prefix="cobot-pg-"))  # not under pytest's root-only tmp dirs
    if as_user:
        os.chown(directory, account.pw_uid, account.pw_gid)
    server = PostgresServer(bindir, directory, as_user)
    try:
        server.init()
        yield server
    finally:
        if server.running():
            try:
                server.stop("immediate")
            except (RuntimeError, subprocess.TimeoutExpired):
                pid = int((server.data / "postmaster.pid").read_text().split()[0])
                os.kill(pid, signal.SIGKILL)
        shutil.rmtree(directory, ignore_errors=True)
