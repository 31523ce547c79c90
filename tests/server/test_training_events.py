"""Training progress on /api/events: a real run through the embedded consumer streams
``training.progress`` and one ``training.finished``; the watcher behind it, on SQLite and
PostgreSQL; and the lifespan task that reads only while someone listens, off the event loop."""

from __future__ import annotations

import asyncio
import threading
import time

import pytest
from sqlalchemy import update

from server.db.database import Database
from server.db.models import TrainingRun, utcnow
from server.services import training_runs as runs
from server.services.training_events import TrainingWatcher, publish_training_progress

# -- through the WebSocket, with a real run on the embedded consumer --------------------------


def test_a_training_run_streams_its_progress_and_finishes_once(app, client, pick_demonstration):
    demo, _, pick = pick_demonstration(app.state.database)
    config = {"iterations": 100, "batch_size": 16, "checkpoint_every": 50, "eval_samples": 32}
    progress, finished = [], []
    with client.websocket_connect("/api/events") as events:
        run = client.post(f"/api/demonstrations/{demo}/steps/{pick}/train", json={"config": config}).json()
        deadline = time.monotonic() + 180
        after_finish = None
        while time.monotonic() < (after_finish or deadline):
            message = events.receive_json()  # robot_state keeps coming, so this never blocks long
            data = message["data"]
            if message["type"] == "training.progress" and data["id"] == run["id"]:
                progress.append(data)
            elif message["type"] == "training.finished" and data["id"] == run["id"]:
                finished.append(data)
                after_finish = time.monotonic() + 1.5  # listen on: no second finished event
    assert len(finished) == 1, f"finished events: {finished}; progress: {progress}"
    done = finished[0]
    assert done["status"] == "succeeded" and done["error"] is None and done["step_id"] == pick
    assert done["iteration"] == 100 and "q_accuracy" in done["metrics"]

    iterations = [p["iteration"] for p in progress]
    assert iterations == sorted(iterations) and iterations[-1] == 100
    assert any(0 < i < 100 for i in iterations), iterations  # seen while it ran, not only at the end
    assert all(p["iterations"] == 100 and p["step_id"] == pick for p in progress)
    running = [p for p in progress if p["status"] == "running" and p["iteration"] > 0]
    assert running and all(isinstance(p["loss"], float) and p["loss"] > 0 for p in running)


# -- the watcher ------------------------------------------------------------------------------


@pytest.fixture
def database(database_url):
    db = Database.open(database_url)
    yield db
    db.dispose()


def poll(watcher: TrainingWatcher, database: Database) -> list[tuple[str, dict]]:
    with database.read_session() as session:
        return watcher.poll(session)


def write(database: Database, run_id: int, **values) -> None:
    with database.transaction() as session:
        session.execute(update(TrainingRun).where(TrainingRun.id == run_id).values(**values))


def test_the_watcher_reports_changes_of_iteration_and_status_and_the_end_once(database, pick_demonstration):
    _, _, pick = pick_demonstration(database)
    with database.session() as session:
        run = runs.create_run(session, pick, {"iterations": 10})
    watcher = TrainingWatcher()

    assert poll(watcher, database) == [("training.progress", {
        "id": run.id, "step_id": pick, "status": "queued", "iteration": 0, "iterations": 10, "loss": None})]
    assert poll(watcher, database) == []  # nothing changed

    write(database, run.id, status="running", iteration=4, loss_curve=[0.5, 0.4, 0.3, 0.25])
    [(kind, data)] = poll(watcher, database)
    assert kind == "training.progress" and data["iteration"] == 4 and data["loss"] == 0.25
    assert data["status"] == "running"

    write(database, run.id, status="succeeded", iteration=10, loss_curve=[0.2] * 10,
          metrics={"q_accuracy": 0.9}, finished_at=utcnow())
    events = poll(watcher, database)
    assert [kind for kind, _ in events] == ["training.progress", "training.finished"]
    assert events[1][1] == {"id": run.id, "step_id": pick, "status": "succeeded", "iteration": 10,
                            "iterations": 10, "metrics": {"q_accuracy": 0.9}, "error": None}
    assert poll(watcher, database) == []  # finished once


def test_a_run_that_starts_and_ends_between_two_reads_is_reported(database, pick_demonstration):
    _, _, pick = pick_demonstration(database)
    watcher = TrainingWatcher()
    assert poll(watcher, database) == []
    with database.session() as session:
        run = runs.create_run(session, pick, {"iterations": 5})
    write(database, run.id, status="failed", error="RuntimeError: out of memory", finished_at=utcnow())

    events = poll(watcher, database)
    assert [kind for kind, _ in events] == ["training.progress", "training.finished"]
    assert events[1][1]["status"] == "failed" and events[1][1]["error"] == "RuntimeError: out of memory"


def test_runs_that_ended_before_anyone_listened_are_not_reported(database, pick_demonstration):
    _, _, pick = pick_demonstration(database)
    with database.session() as session:
        old = runs.create_run(session, pick, {"iterations": 5})
    write(database, old.id, status="succeeded", finished_at=utcnow())
    watcher = TrainingWatcher()
    assert poll(watcher, database) == []

    with database.session() as session:
        runs.cancel_run(session, runs.create_run(session, pick, {"iterations": 5}).id)
    assert [kind for kind, _ in poll(watcher, database)] == ["training.progress", "training.finished"]
    watcher.forget()
    assert poll(watcher, database) == []


# -- the lifespan task ------------------------------------------------------------------------


class FakeBus:
    def __init__(self) -> None:
        self.subscriber_count = 0
        self.published: list[tuple[str, dict]] = []

    def publish(self, event_type, data) -> None:
        self.published.append((event_type, data))


class SlowDatabase:
    """Every read blocks its thread for ``delay`` seconds and then fails."""

    def __init__(self, delay: float) -> None:
        self.delay = delay
        self.reads = 0
        self.threads: set[str] = set()

    def read_session(self):
        self.reads += 1
        self.threads.add(threading.current_thread().name)
        time.sleep(self.delay)
        raise ConnectionError("no database in this test")


def test_the_task_reads_only_while_someone_listens_and_never_blocks_the_event_loop():
    bus, database = FakeBus(), SlowDatabase(delay=0.3)

    async def scenario() -> tuple[int, ...]:
        task = asyncio.create_task(publish_training_progress(bus, database, period=0.02))
        await asyncio.sleep(0.3)
        reads_alone = database.reads
        bus.subscriber_count = 1
        ticks, started = 0, time.monotonic()
        while time.monotonic() - started < 1.0:  # the loop keeps turning during the slow reads
            await asyncio.sleep(0.01)
            ticks += 1
        reads_listened = database.reads
        bus.subscriber_count = 0
        await asyncio.sleep(0.4)  # a read in flight finishes
        settled = database.reads
        await asyncio.sleep(0.3)
        task.cancel()
        return reads_alone, reads_listened, ticks, settled, database.reads

    reads_alone, reads_listened, ticks, settled, final = asyncio.run(scenario())
    assert reads_alone == 0
    assert reads_listened >= 2 and ticks >= 50
    assert final == settled  # no reads once the listener left
    assert threading.main_thread().name not in database.threads
    assert bus.published == []
