"""COBOT_AUTO_TRAIN: recording a pick step or adding an example to one queues a training run for
it (superseding one still active), on SQLite and PostgreSQL; with it off, nothing is queued; and
recording never fails because of it. The apps here have no consumer: runs stay queued."""

from __future__ import annotations

import pytest
from sqlalchemy import select

from server.db.models import TrainingRun


@pytest.fixture
def robot_at_ready(robot):
    robot.open_gripper()
    robot.home()
    robot.reset_scene("default")
    return robot


@pytest.fixture(params=["sqlite", "postgresql"])
def auto_training(request, app_factory, robot_at_ready):
    """(app, client) with auto-train on."""
    return app_factory(request.param, auto_train=True, embedded_worker=False)


def ok(response, status: int = 201) -> dict:
    assert response.status_code == status, response.text
    return response.json()


def record_pick(client) -> tuple[int, dict]:
    """A demonstration with a hover step and a pick step: (its id, the recorded pick)."""
    demo = ok(client.post("/api/demonstrations", json={"name": "auto"}))["id"]
    ok(client.post(f"/api/demonstrations/{demo}/steps", json={"action": "move"}))
    return demo, ok(client.post(f"/api/demonstrations/{demo}/steps", json={"action": "pick"}))


def runs_of(client, step_id: int) -> list[dict]:
    return ok(client.get("/api/training-runs", params={"step_id": step_id}), 200)["items"]  # newest first


def test_recording_a_pick_step_queues_a_training_run_for_it(auto_training):
    _, client = auto_training
    with client.websocket_connect("/api/events") as events:
        demo, pick = record_pick(client)
        queued = next(m for m in iter(events.receive_json, None) if m["type"] == "training.queued")

    [run] = runs_of(client, pick["id"])
    assert pick["training_run_id"] == run["id"] == queued["data"]["id"]
    assert run["status"] == "queued" and run["total_iterations"] == 1000  # the paper's defaults
    move = ok(client.get(f"/api/demonstrations/{demo}"), 200)["steps"][0]
    assert runs_of(client, move["id"]) == []  # move steps are not trained


def test_an_example_cancels_the_active_run_and_queues_one_with_the_same_config(auto_training):
    _, client = auto_training
    demo, pick = record_pick(client)
    base = f"/api/demonstrations/{demo}/steps/{pick['id']}"
    ok(client.post(f"/api/training-runs/{pick['training_run_id']}/cancel"), 200)
    custom = ok(client.post(f"{base}/train", json={"config": {"iterations": 50, "batch_size": 8}}), 202)

    example = ok(client.post(f"{base}/examples"))

    newest, superseded, cancelled = runs_of(client, pick["id"])
    assert example["training_run_id"] == newest["id"] and newest["status"] == "queued"
    assert superseded["id"] == custom["id"] and superseded["status"] == "cancelled"
    assert newest["total_iterations"] == 50 and newest["config"] == custom["config"]
    assert cancelled["id"] == pick["training_run_id"]


def test_recording_succeeds_when_the_queue_fails_and_the_run_waits_queued_for_the_reaper(auto_training,
                                                                                       monkeypatch):
    import time

    from server.services.training_process import RunReaper
    from workers.consumer import TrainingConsumer

    app, client = auto_training
    queue = app.state.training.queue

    def broken(run_id):
        raise ConnectionError("redis is down")

    monkeypatch.setattr(queue, "enqueue", broken)
    demo, pick = record_pick(client)

    assert pick["gripper"]["action"] == "close"
    [run] = runs_of(client, pick["id"])
    assert pick["training_run_id"] == run["id"]
    assert run["status"] == "queued" and run["error"] is None  # the row is the truth
    assert run["id"] not in queue.pending_run_ids()
    monkeypatch.undo()  # the queue is back: a consumer's reaper puts the run's task on it
    time.sleep(0.1)
    assert TrainingConsumer(queue, RunReaper(app.state.database.url, 0.05)).reap() == [run["id"]]
    assert queue.pending_run_ids() == {run["id"]}
    example = ok(client.post(f"/api/demonstrations/{demo}/steps/{pick['id']}/examples"))
    assert runs_of(client, pick["id"])[0]["id"] == example["training_run_id"]


def test_with_auto_train_off_recording_queues_nothing(app, client, robot_at_ready):
    assert app.state.settings.auto_train is False
    demo, pick = record_pick(client)
    example = ok(client.post(f"/api/demonstrations/{demo}/steps/{pick['id']}/examples"))
    assert pick["training_run_id"] is None and example["training_run_id"] is None
    with app.state.database.session() as session:
        assert session.scalars(select(TrainingRun).where(TrainingRun.step_id == pick["id"])).all() == []


def test_auto_train_is_on_by_default_and_off_with_the_environment(monkeypatch):
    from server.core.config import Settings

    monkeypatch.delenv("COBOT_AUTO_TRAIN", raising=False)
    assert Settings().auto_train is True
    monkeypatch.setenv("COBOT_AUTO_TRAIN", "0")
    assert Settings().auto_train is False
