"""Training runs through real consumer processes (``cobot worker``) on the SQLite and the Redis
queue, and a worker killed mid-run whose run another worker resumes."""

from __future__ import annotations

import os
import time
import uuid

import pytest

from server.core.config import Settings
from server.db.database import Database
from server.process import WorkerProcess
from server.services import training_runs as runs
from server.services.training_process import RunReaper, training_queue
from workers.graspnet import model_from_bytes


@pytest.fixture
def setup(tmp_path, sqlite_url, request):
    """``make(redis=False)`` -> (settings, env for workers, database); workers started through
    ``start(env)`` are stopped at the end."""
    workers: list[WorkerProcess] = []
    databases: list[Database] = []

    def make(redis: bool = False):
        env = {"COBOT_DATA_DIR": str(tmp_path / "data"), "COBOT_DATABASE_URL": sqlite_url,
               "COBOT_QUEUE_NAME": request.getfixturevalue("redis_queue_name") if redis
               else f"cobot-test-{uuid.uuid4().hex[:8]}",
               "COBOT_TRAINING_STALE_AFTER_S": "2",
               "COBOT_REDIS_URL": request.getfixturevalue("redis_url") if redis else ""}
        settings = Settings(data_dir=env["COBOT_DATA_DIR"], database_url=sqlite_url,
                            queue_name=env["COBOT_QUEUE_NAME"], training_stale_after_s=2,
                            redis_url=env["COBOT_REDIS_URL"] or None)
        database = Database.open(sqlite_url)
        databases.append(database)
        return settings, env, database

    def start(env) -> WorkerProcess:
        worker = WorkerProcess(env).start()
        workers.append(worker)
        return worker

    make.start = start
    yield make
    for worker in workers:
        worker.stop()
    for database in databases:
        database.dispose()


@pytest.mark.parametrize("redis", [False, True], ids=["sqlite-queue", "redis-queue"])
def test_a_short_run_goes_through_a_consumer_process(setup, pick_demonstration, tiny_training, redis,
                                                     wait_for_run):
    settings, env, database = setup(redis=redis)
    _, _, pick = pick_demonstration(database)
    with database.session() as session:
        run = runs.create_run(session, pick, tiny_training)
    queue = training_queue(settings)
    try:
        queue.enqueue(run.id)
    finally:
        queue.close()
    worker = setup.start(env)

    done = wait_for_run(database, run.id, lambda r: r.status not in ("queued", "running"))

    assert done.status == "succeeded", done.error
    assert done.iteration == 20 and "q_accuracy" in done.metrics
    assert str(worker.process.pid) in done.worker_id
    model_from_bytes(done.checkpoint)  # loadable weights


def test_a_killed_worker_s_run_resumes_from_its_checkpoint_on_another_worker(setup, pick_demonstration,
                                                                             wait_for_run):
    settings, env, database = setup()
    _, _, pick = pick_demonstration(database)
    with database.session() as session:
        run = runs.create_run(session, pick, {"iterations": 80, "batch_size": 8, "checkpoint_every": 10,
                                              "eval_samples": 32})
    queue = training_queue(settings)
    try:
        queue.enqueue(run.id)
    finally:
        queue.close()
    first = setup.start(env)
    half = wait_for_run(database, run.id, lambda r: (r.checkpoint_iteration or 0) >= 10)
    first.kill()
    killed_at = wait_for_run(database, run.id, lambda r: True)
    assert killed_at.status == "running" and killed_at.iteration < 80

    second = setup.start(env)
    done = wait_for_run(database, run.id, lambda r: r.status == "succeeded", timeout=180)

    assert str(second.process.pid) in done.worker_id
    assert done.iteration == 80 and len(done.loss_curve) == 80
    resumed_at = 80 - int(done.metrics["train_iterations"])
    assert resumed_at >= half.checkpoint_iteration > 0  # continued, not restarted
    assert done.loss_curve[:10] == half.loss_curve[:10]
    model_from_bytes(done.checkpoint)


@pytest.mark.parametrize("end", ["kill", "stop"])
def test_a_run_whose_worker_ended_before_it_claimed_the_run_is_trained_by_another(
        setup, pick_demonstration, tiny_training, wait_for_run, end):
    """A worker takes the task off the queue, then dies (``kill``) or shuts down (``stop``) while
    its training process starts, before that process claims the run: the run must not stay
    queued forever with no task behind it."""
    settings, env, database = setup()
    _, _, pick = pick_demonstration(database)
    with database.session() as session:
        run = runs.create_run(session, pick, tiny_training)
    queue = training_queue(settings)
    try:
        queue.enqueue(run.id)
        first = setup.start(env)
        deadline = time.monotonic() + 60
        while queue.huey.pending_count() > 0:  # until the worker has taken the task
            assert time.monotonic() < deadline, "the worker never took the task"
            time.sleep(0.01)
        getattr(first, end)()
    finally:
        queue.close()
    assert wait_for_run(database, run.id, lambda r: True).status == "queued"  # never claimed

    second = setup.start(env)
    done = wait_for_run(database, run.id, lambda r: r.status not in ("queued", "running"), timeout=90)

    assert done.status == "succeeded", done.error
    assert str(second.pid) in done.worker_id


def _training_processes() -> list[int]:
    """Pids of the training child processes (``python -m server.services.training_process``) on
    this machine."""
    pids = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/cmdline", "rb") as f:
                    argv = f.read().split(b"\0")
            except OSError:
                continue
            if b"server.services.training_process" in argv:
                pids.append(int(entry))
    return pids


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads process priorities from /proc")
def test_training_runs_at_the_configured_niceness(setup, pick_demonstration, wait_for_run):
    settings, env, database = setup()
    _, _, pick = pick_demonstration(database)
    with database.session() as session:
        run = runs.create_run(session, pick, {"iterations": 400, "batch_size": 8, "eval_samples": 32})
    queue = training_queue(settings)
    try:
        queue.enqueue(run.id)
    finally:
        queue.close()
    before = set(_training_processes())
    worker = setup.start({**env, "COBOT_TRAINING_NICE": "7"})
    wait_for_run(database, run.id, lambda r: r.status == "running" and r.iteration > 0)

    children = [pid for pid in _training_processes() if pid not in before]
    assert children, "no training process found while the run was running"
    base = os.getpriority(os.PRIO_PROCESS, worker.process.pid)
    assert [os.getpriority(os.PRIO_PROCESS, pid) for pid in children] == [min(19, base + 7)] * len(children)
    with database.session() as session:
        runs.cancel_run(session, run.id)


def test_after_a_database_outage_the_reaper_gives_live_runs_a_stale_time_to_beat_again(
        setup, pick_demonstration, tiny_training, monkeypatch):
    """Every heartbeat is as old as the outage once the database is back: the reaper's first
    rounds must not take the runs for dead (their workers beat again within half a second), but
    one whose worker really died is re-queued a stale time later."""
    from workers.consumer import ServiceUnavailable, TrainingConsumer

    settings, _, database = setup()
    _, _, pick = pick_demonstration(database)
    with database.session() as session:
        run = runs.create_run(session, pick, tiny_training)
        assert runs.claim_run(session, run.id, "a worker")
    queue = training_queue(settings)
    run_reaper = RunReaper(settings.database_url, stale_after_s=1.0)
    reaper = TrainingConsumer(queue, run_reaper)
    time.sleep(1.2)  # the database is down meanwhile: the heartbeat goes stale
    monkeypatch.setattr(run_reaper, "database_url", "postgresql+psycopg://postgres@127.0.0.1:1/down")
    with pytest.raises(ServiceUnavailable, match="database is unavailable"):
        reaper.reap()
    monkeypatch.undo()  # the database is back
    assert reaper.reap() == []  # stale, but its worker has had no chance to beat yet
    time.sleep(1.1)
    assert reaper.reap() == [run.id]  # a stale time later: its worker is gone
    queue.close()



def test_while_redis_is_away_the_consumer_logs_a_warning_line_a_minute_not_tracebacks():
    import logging

    import redis

    from workers.consumer import _QueueOutageLog

    records = []
    handler = logging.Handler()
    handler.emit = records.append
    worker_log = logging.getLogger(f"test.huey.consumer.Worker.{uuid.uuid4().hex[:6]}")
    worker_log.addHandler(handler)
    worker_log.addFilter(_QueueOutageLog(every_s=60.0))
    for _ in range(3):
        try:
            raise redis.ConnectionError("Error 111 connecting to 127.0.0.1:6379. Connection refused.")
        except redis.ConnectionError:
            worker_log.exception("Error reading from queue")
    try:
        raise ValueError("a bug")
    except ValueError:
        worker_log.exception("Error reading from queue")  # anything else: as huey logs it
    assert [r.levelname for r in records] == ["WARNING", "ERROR"]
    assert records[0].exc_info is None and "Connection refused" in records[0].getMessage()
    assert records[1].exc_info is not None
