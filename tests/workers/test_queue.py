"""Training runs through real consumer processes (``cobot worker``) on the SQLite and the Redis
queue, and a worker killed mid-run whose run another worker resumes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import uuid

import pytest

from server.core.config import Settings
from server.db.database import Database
from workers import runs
from workers.graspnet import model_from_bytes
from workers.queue import TrainingQueue

REDIS_URL = os.environ.get("COBOT_TEST_REDIS_URL", "redis://127.0.0.1:6379/0")


def _redis_or_skip() -> str:
    import redis

    try:
        redis.Redis.from_url(REDIS_URL, socket_connect_timeout=1).ping()
    except redis.RedisError as exc:
        pytest.skip(f"Redis not reachable at {REDIS_URL}: {exc}")
    return REDIS_URL


class Worker:
    def __init__(self, env: dict[str, str]) -> None:
        self.process = subprocess.Popen([sys.executable, "-m", "server.cli", "worker", "--log-level", "warning"],
                                        env={**os.environ, **env})

    def kill(self) -> None:
        self.process.send_signal(signal.SIGKILL)
        self.process.wait(timeout=10)

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.kill()


@pytest.fixture
def setup(tmp_path, sqlite_url):
    """``make(redis=False)`` -> (settings, env for workers, database); workers started through
    ``start(env)`` are stopped at the end."""
    workers: list[Worker] = []
    databases: list[Database] = []

    def make(redis: bool = False):
        env = {"COBOT_DATA_DIR": str(tmp_path / "data"), "COBOT_DATABASE_URL": sqlite_url,
               "COBOT_QUEUE_NAME": f"cobot-test-{uuid.uuid4().hex[:8]}",
               "COBOT_TRAINING_STALE_AFTER_S": "2", "COBOT_REDIS_URL": _redis_or_skip() if redis else ""}
        settings = Settings(data_dir=env["COBOT_DATA_DIR"], database_url=sqlite_url,
                            queue_name=env["COBOT_QUEUE_NAME"], training_stale_after_s=2,
                            redis_url=env["COBOT_REDIS_URL"] or None)
        database = Database.open(sqlite_url)
        databases.append(database)
        return settings, env, database

    def start(env) -> Worker:
        worker = Worker(env)
        workers.append(worker)
        return worker

    make.start = start
    yield make
    for worker in workers:
        worker.stop()
    for database in databases:
        database.dispose()


def _wait(database, run_id, done, timeout=120.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        with database.session() as session:
            run = runs.get_run(session, run_id)
        if done(run):
            return run
        time.sleep(0.2)
    raise AssertionError(f"run {run_id} still {run.status} at iteration {run.iteration} after {timeout} s")


@pytest.mark.parametrize("redis", [False, True], ids=["sqlite-queue", "redis-queue"])
def test_a_short_run_goes_through_a_consumer_process(setup, pick_demonstration, tiny_training, redis):
    settings, env, database = setup(redis=redis)
    _, _, pick = pick_demonstration(database)
    with database.session() as session:
        run = runs.create_run(session, pick, tiny_training)
    queue = TrainingQueue.from_settings(settings)
    try:
        queue.enqueue(run.id)
    finally:
        queue.close()
    worker = setup.start(env)

    done = _wait(database, run.id, lambda r: r.status not in ("queued", "running"))

    assert done.status == "succeeded", done.error
    assert done.iteration == 20 and "q_accuracy" in done.metrics
    assert str(worker.process.pid) in done.worker_id
    model_from_bytes(done.checkpoint)  # loadable weights


def test_a_killed_worker_s_run_resumes_from_its_checkpoint_on_another_worker(setup, pick_demonstration):
    settings, env, database = setup()
    _, _, pick = pick_demonstration(database)
    with database.session() as session:
        run = runs.create_run(session, pick, {"iterations": 80, "batch_size": 8, "checkpoint_every": 10,
                                              "eval_samples": 32})
    queue = TrainingQueue.from_settings(settings)
    try:
        queue.enqueue(run.id)
    finally:
        queue.close()
    first = setup.start(env)
    half = _wait(database, run.id, lambda r: (r.checkpoint_iteration or 0) >= 10)
    first.kill()
    killed_at = _wait(database, run.id, lambda r: True)
    assert killed_at.status == "running" and killed_at.iteration < 80

    second = setup.start(env)
    done = _wait(database, run.id, lambda r: r.status == "succeeded", timeout=180)

    assert str(second.process.pid) in done.worker_id
    assert done.iteration == 80 and len(done.loss_curve) == 80
    resumed_at = 80 - int(done.metrics["train_iterations"])
    assert resumed_at >= half.checkpoint_iteration > 0  # continued, not restarted
    assert done.loss_curve[:10] == half.loss_curve[:10]
    model_from_bytes(done.checkpoint)


def _training_processes() -> list[int]:
    """Pids of the training child processes (``python -m workers.process``) on this machine."""
    pids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/cmdline", "rb") as f:
                    argv = f.read().split(b"\0")
            except OSError:
                continue
            if b"workers.process" in argv:
                pids.append(int(entry))
    return pids


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads process priorities from /proc")
def test_training_runs_at_the_configured_niceness(setup, pick_demonstration):
    settings, env, database = setup()
    _, _, pick = pick_demonstration(database)
    with database.session() as session:
        run = runs.create_run(session, pick, {"iterations": 400, "batch_size": 8, "eval_samples": 32})
    queue = TrainingQueue.from_settings(settings)
    try:
        queue.enqueue(run.id)
    finally:
        queue.close()
    before = set(_training_processes())
    worker = setup.start({**env, "COBOT_TRAINING_NICE": "7"})
    _wait(database, run.id, lambda r: r.status == "running" and r.iteration > 0)

    children = [pid for pid in _training_processes() if pid not in before]
    assert children, "no training process found while the run was running"
    base = os.getpriority(os.PRIO_PROCESS, worker.process.pid)
    assert [os.getpriority(os.PRIO_PROCESS, pid) for pid in children] == [min(19, base + 7)] * len(children)
    with database.session() as session:
        runs.cancel_run(session, run.id)
