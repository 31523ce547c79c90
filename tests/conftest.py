"""Fixtures shared by every test package."""

from __future__ import annotations

import contextlib
import os
import uuid
from collections.abc import Iterator

import pytest

# The PostgreSQL server of this machine and of CI; tests that need it skip where it is absent.
POSTGRES_ADMIN_URL = os.environ.get("COBOT_TEST_POSTGRES_URL",
                                    "postgresql+psycopg://postgres@127.0.0.1:5432/test")
# The Redis of this machine and of CI; tests that need it skip where it is absent.
REDIS_URL = os.environ.get("COBOT_TEST_REDIS_URL", "redis://127.0.0.1:6379/0")
# The apps and servers of the tests start no 3D view (they would all want port 8080); the tests
# of the view turn it on, on a free port (tests/server/test_viewer.py, tests/ui/test_viewer.py).
os.environ.setdefault("COBOT_VISER_ENABLED", "false")
# Starlette's TestClient sends "Host: testserver", which the server refuses by default
# (COBOT_ALLOWED_HOSTS); the tests of that check set the hosts they test.
os.environ.setdefault("COBOT_ALLOWED_HOSTS", "testserver,localhost,127.0.0.1,::1")


@pytest.fixture(scope="session")
def postgres_server_url() -> str:
    from sqlalchemy import create_engine, text
    from sqlalchemy.exc import OperationalError

    engine = create_engine(POSTGRES_ADMIN_URL, isolation_level="AUTOCOMMIT")
    try:
        with engine.connect() as connection:
            connection.execute(text("SELECT 1"))
    except OperationalError as exc:
        pytest.skip(f"PostgreSQL not reachable at {POSTGRES_ADMIN_URL}: {exc.orig}")
    finally:
        engine.dispose()
    return POSTGRES_ADMIN_URL


@contextlib.contextmanager
def _fresh_postgres_database(server_url: str) -> Iterator[str]:
    from sqlalchemy import create_engine, text
    from sqlalchemy.engine import make_url

    name = f"cobot_test_{uuid.uuid4().hex[:12]}"
    admin = create_engine(server_url, isolation_level="AUTOCOMMIT")
    with admin.connect() as connection:
        connection.execute(text(f'CREATE DATABASE "{name}"'))
    try:
        yield make_url(server_url).set(database=name).render_as_string(hide_password=False)
    finally:
        with admin.connect() as connection:
            connection.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


@pytest.fixture(scope="session")
def fresh_postgres_database(postgres_server_url: str):
    """``with fresh_postgres_database() as url:`` a fresh, empty PostgreSQL database for the
    block (for fixtures whose scope is wider than a test's)."""
    return lambda: _fresh_postgres_database(postgres_server_url)


@pytest.fixture
def postgres_url(postgres_server_url: str):
    """A fresh, empty PostgreSQL database, dropped afterwards."""
    with _fresh_postgres_database(postgres_server_url) as url:
        yield url


@pytest.fixture
def sqlite_url(tmp_path) -> str:
    return f"sqlite:///{tmp_path / 'cobot.db'}"


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request) -> str:
    """Each test using this runs once on SQLite and once on PostgreSQL."""
    return request.getfixturevalue("sqlite_url" if request.param == "sqlite" else "postgres_url")


@pytest.fixture(scope="session")
def redis_url() -> str:
    import redis

    try:
        redis.Redis.from_url(REDIS_URL, socket_connect_timeout=1).ping()
    except redis.RedisError as exc:
        pytest.skip(f"Redis not reachable at {REDIS_URL}: {exc}")
    return REDIS_URL


@pytest.fixture
def redis_queue_name(redis_url: str) -> Iterator[str]:
    """A training queue name of this test's own on the Redis at ``redis_url``; its keys are
    deleted afterwards."""
    from huey import RedisHuey

    name = f"cobot-test-{uuid.uuid4().hex[:8]}"
    yield name
    RedisHuey(name, url=redis_url).storage.flush_all()


@pytest.fixture(scope="session")
def wait_for_run():
    """``wait(database, run_id, done, timeout=120) -> TrainingRun``: poll the run's row until
    ``done(run)``; AssertionError saying where it stands if that takes longer."""
    import time

    from server.services import training_runs as runs

    def wait(database, run_id: int, done, timeout: float = 120.0):
        deadline = time.monotonic() + timeout
        while True:
            with database.session() as session:
                run = runs.get_run(session, run_id)
            if done(run):
                return run
            if time.monotonic() > deadline:
                raise AssertionError(f"run {run_id} still {run.status} at iteration {run.iteration} "
                                     f"after {timeout} s")
            time.sleep(0.2)

    return wait


@pytest.fixture
def live_server_factory(tmp_path):
    """Start (and restart) ``cobot serve`` processes sharing one data dir; auto-train is off
    unless ``COBOT_AUTO_TRAIN`` is given."""
    from server.process import ServerProcess

    servers: list[ServerProcess] = []

    def start(**env: str) -> ServerProcess:
        server = ServerProcess(tmp_path / "data", {"COBOT_AUTO_TRAIN": "false", **env}).start()
        servers.append(server)
        return server

    yield start
    for server in servers:
        server.stop()


TINY_TRAINING = {"iterations": 20, "batch_size": 16, "checkpoint_every": 10, "eval_samples": 32}
"""A training config that runs in about a second: for tests of the machinery, not the model."""


@pytest.fixture
def tiny_training() -> dict:
    return dict(TINY_TRAINING)


@pytest.fixture(scope="session")
def pick_demonstration():
    """``make(database, seed=0, hover_frame=True, name="pick")`` stores a demonstration of a move
    step (the hover pose, with a synthetic frame unless ``hover_frame`` is false) and a pick step;
    returns (demonstration id, move step id, pick step id)."""
    from server.services import demonstrations as store
    from server.services.frames import encode_png
    from workers import synthetic

    pose = dict(ee_position=(0.4, 0.0, 0.4), ee_orientation=(1.0, 0.0, 0.0, 0.0),
                joint_positions=(0.0, -0.5, 0.0, -2.0, 0.0, 1.6, 0.8), gripper_width=0.08)

    def snapshot(seed):
        if seed is None:
            return store.Snapshot(**pose)
        frame, _ = synthetic.hover_frame(seed=seed)
        return store.Snapshot(**pose, png=encode_png(frame), width=frame.shape[1], height=frame.shape[0])

    def make(database, seed: int = 0, hover_frame: bool = True, name: str = "pick"):
        with database.session() as session:
            demo = store.create_demonstration(session, name)
            move = store.add_step(session, demo.id, "move", snapshot(seed if hover_frame else None))
            pick = store.add_step(session, demo.id, "pick", snapshot(None))
            return demo.id, move.id, pick.id

    make.snapshot = snapshot
    return make
