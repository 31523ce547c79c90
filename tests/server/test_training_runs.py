"""Training runs in the database, executed in the test's process (no queue), on SQLite and
PostgreSQL."""

from __future__ import annotations

import threading
import time
from datetime import timedelta

import pytest
from pydantic import BaseModel, ConfigDict, Field, ValidationError
from sqlalchemy import update

from server.db.database import Database
from server.db.models import Step, TrainingRun, utcnow
from server.errors import Conflict, InvalidRequest, NotFound
from server.services import demonstrations as store
from server.services import training_runs as runs
from server.services.training_kinds import RunKind, load_training_data, register_kind
from workers.graspnet import GraspNet, state_dict_from_bytes
from workers.training import Checkpoint, TrainingResult


@pytest.fixture
def database(database_url):
    db = Database.open(database_url)
    yield db
    db.dispose()


def _run(database, run_id) -> TrainingRun:
    with database.session() as session:
        return runs.get_run(session, run_id)


def test_a_short_run_stores_loadable_weights_metrics_and_the_loss_curve(database, pick_demonstration,
                                                                        tiny_training):
    _, _, pick = pick_demonstration(database)
    pick_demonstration(database, seed=1, name="other")  # its hover frame becomes a negative
    with database.session() as session:
        run = runs.create_run(session, pick, tiny_training)
    assert run.status == "queued" and run.total_iterations == 20

    assert runs.execute_run(database.url, run.id, "test-worker") == "succeeded"

    done = _run(database, run.id)
    assert done.status == "succeeded" and done.worker_id == "test-worker"
    assert done.iteration == done.checkpoint_iteration == 20
    assert len(done.loss_curve) == 20
    assert {"q_accuracy", "angle_error_rad"} <= set(done.metrics)
    assert done.started_at is not None and done.finished_at is not None and done.error is None
    GraspNet().load_state_dict(state_dict_from_bytes(done.checkpoint))
    with database.session() as session:
        assert runs.latest_weights(session, pick) == done.checkpoint


def test_examples_are_extra_positives(database, pick_demonstration, tiny_training):
    demo, _, pick = pick_demonstration(database)
    with database.session() as session:
        store.add_example(session, demo, pick, pick_demonstration.snapshot(3))
        step = session.get(Step, pick)
        data = load_training_data(session, step)
    assert len(data.hover_frames) == 2 and data.negative_frames == []


def test_a_run_is_refused_for_a_move_step_or_a_pick_without_hover_frame(database, pick_demonstration):
    _, move, _ = pick_demonstration(database)
    _, _, blind_pick = pick_demonstration(database, hover_frame=False)
    with database.session() as session:
        with pytest.raises(InvalidRequest, match="only pick steps"):
            runs.create_run(session, move)
        with pytest.raises(InvalidRequest, match="no hover frame"):
            runs.create_run(session, blind_pick)
        with pytest.raises(NotFound):
            runs.create_run(session, 999_999)


def test_a_bad_config_names_the_field(database, pick_demonstration):
    _, _, pick = pick_demonstration(database)
    with database.session() as session, pytest.raises(ValidationError, match="iterations"):
        runs.create_run(session, pick, {"iterations": -3})


def test_a_second_active_run_for_a_step_is_a_conflict(database, pick_demonstration, tiny_training):
    _, _, pick = pick_demonstration(database)
    with database.session() as session:
        runs.create_run(session, pick, tiny_training)
        with pytest.raises(Conflict, match="already has an active"):
            runs.create_run(session, pick, tiny_training)


def test_replacing_a_run_cancels_the_active_one_and_keeps_its_config(database, pick_demonstration):
    _, _, pick = pick_demonstration(database)
    with database.session() as session:
        old = runs.create_run(session, pick, {"iterations": 30, "batch_size": 8})
        assert runs.claim_run(session, old.id, "worker")
        new, cancelled = runs.replace_run(session, pick)
    assert cancelled == [old.id]
    assert _run(database, old.id).status == "cancelled" and _run(database, old.id).finished_at is not None
    assert new.status == "queued" and new.total_iterations == 30 and new.config == old.config

    with database.session() as session:
        newest, cancelled = runs.replace_run(session, pick, {"iterations": 5})
    assert cancelled == [new.id] and newest.total_iterations == 5


def test_replacing_without_an_earlier_run_queues_one_with_the_defaults(database, pick_demonstration):
    _, move, pick = pick_demonstration(database)
    with database.session() as session:
        run, cancelled = runs.replace_run(session, pick)
        assert cancelled == [] and run.total_iterations == 1000
        with pytest.raises(InvalidRequest, match="only pick steps"):
            runs.replace_run(session, move)


def test_the_latest_checkpoint_is_found_without_its_bytes(database, pick_demonstration):
    _, _, pick = pick_demonstration(database)
    _, _, untrained = pick_demonstration(database, seed=1, name="untrained")
    with database.session() as session:
        trained = runs.create_run(session, pick, {"iterations": 10})
    write = dict(status="succeeded", checkpoint=b"weights", checkpoint_iteration=7)
    with database.transaction() as session:
        session.execute(update(TrainingRun).where(TrainingRun.id == trained.id).values(**write))
    with database.session() as session:
        runs.create_run(session, pick, {"iterations": 10})  # newer, but no checkpoint yet
        assert runs.latest_checkpoint(session, pick) == (trained.id, 7)
        assert runs.run_checkpoint(session, trained.id) == (7, b"weights")
        assert runs.latest_checkpoint(session, untrained) is None


def test_only_one_worker_can_claim_a_run(database, pick_demonstration, tiny_training):
    _, _, pick = pick_demonstration(database)
    with database.session() as session:
        run = runs.create_run(session, pick, tiny_training)
        assert runs.claim_run(session, run.id, "a")
        assert not runs.claim_run(session, run.id, "b")
    # a silent worker's run can be taken over
    with database.transaction() as session:
        session.execute(update(TrainingRun).where(TrainingRun.id == run.id)
                        .values(heartbeat_at=utcnow() - timedelta(seconds=120)))
    with database.session() as session:
        assert runs.claim_run(session, run.id, "b")
    assert _run(database, run.id).worker_id == "b"


def test_cancelling_stops_a_running_run_within_a_second(database, pick_demonstration):
    _, _, pick = pick_demonstration(database)
    with database.session() as session:
        run = runs.create_run(session, pick, {"iterations": 100_000, "batch_size": 8})
    outcome = {}
    worker = threading.Thread(target=lambda: outcome.update(
        status=runs.execute_run(database.url, run.id, "w")))
    worker.start()
    deadline = time.monotonic() + 60
    while _run(database, run.id).iteration < 5 and time.monotonic() < deadline:
        time.sleep(0.1)
    with database.session() as session:
        assert runs.cancel_run(session, run.id).status == "cancelled"
    cancelled_at = time.monotonic()
    worker.join(timeout=10)
    assert not worker.is_alive() and time.monotonic() - cancelled_at < 1.5
    assert outcome["status"] == "stopped"
    after = _run(database, run.id)
    assert after.status == "cancelled" and after.finished_at is not None
    with database.session() as session, pytest.raises(Conflict, match="already cancelled"):
        runs.cancel_run(session, run.id)


def test_a_run_resumes_from_its_checkpoint(database, pick_demonstration, tiny_training):
    _, _, pick = pick_demonstration(database)
    with database.session() as session:
        run = runs.create_run(session, pick, tiny_training)
    # a worker that goes away after its first checkpoint, leaving the run running
    gone = threading.Event()

    def abandon() -> bool:
        return _run(database, run.id).checkpoint_iteration is not None or gone.is_set()

    assert runs.execute_run(database.url, run.id, "first", abandon=abandon) == "stopped"
    half = _run(database, run.id)
    assert half.status == "running" and half.checkpoint_iteration == 10
    with database.session() as session:
        assert runs.requeue_stale_runs(session, stale_after_s=3600) == []
        time.sleep(0.2)
        assert runs.requeue_stale_runs(session, stale_after_s=0.1) == [run.id]
    assert _run(database, run.id).status == "queued"

    assert runs.execute_run(database.url, run.id, "second") == "succeeded"
    done = _run(database, run.id)
    assert done.worker_id == "second" and done.iteration == 20 and len(done.loss_curve) == 20
    assert done.loss_curve[:10] == half.loss_curve[:10]


def test_a_queued_run_no_task_stands_for_is_found_once_it_has_waited_long_enough(database, pick_demonstration,
                                                                                tiny_training):
    _, _, pick = pick_demonstration(database)
    with database.session() as session:
        run = runs.create_run(session, pick, tiny_training)
        assert runs.requeue_lost_runs(session, pending=set(), stale_after_s=3600) == []  # just queued
        time.sleep(0.2)
        assert runs.requeue_lost_runs(session, pending={run.id}, stale_after_s=0.1) == []  # its task waits
        assert runs.requeue_lost_runs(session, pending=set(), stale_after_s=0.1) == [run.id]  # no task
        runs.mark_taken(session, run.id)  # a worker took the task: its training process starts
        assert runs.requeue_lost_runs(session, pending=set(), stale_after_s=3600) == []
        time.sleep(0.2)
        assert runs.requeue_lost_runs(session, pending=set(), stale_after_s=0.1) == [run.id]  # and died
        assert runs.claim_run(session, run.id, "worker")
        assert runs.requeue_lost_runs(session, pending=set(), stale_after_s=0.1) == []  # claimed


def test_a_worker_that_stops_gives_back_its_run_claimed_or_not(database, pick_demonstration, tiny_training):
    _, _, pick = pick_demonstration(database)
    with database.session() as session:
        run = runs.create_run(session, pick, tiny_training)
        assert runs.release_run(session, run.id, "worker")  # taken off the queue, not claimed yet
        assert runs.claim_run(session, run.id, "worker")
        assert not runs.release_run(session, run.id, "another worker")
        assert runs.release_run(session, run.id, "worker")
    assert _run(database, run.id).status == "queued"
    with database.session() as session:
        runs.cancel_run(session, run.id)
        assert not runs.release_run(session, run.id, "worker")  # over: nothing to enqueue


@pytest.mark.parametrize("skew_s", [-3600.0, 3600.0], ids=["worker-clock-behind", "worker-clock-ahead"])
def test_heartbeats_go_by_the_database_clock_not_the_workers(postgres_url, pick_demonstration,
                                                              tiny_training, monkeypatch, skew_s):
    """A worker on a machine whose clock is an hour off writes the same heartbeats as one whose
    clock is right: its live run is not re-queued (clock behind), and its run goes stale when it
    dies (clock ahead: a heartbeat written an hour into the future would keep it alive)."""
    database = Database.open(postgres_url)
    try:
        _, _, pick = pick_demonstration(database)
        with database.session() as session:
            run = runs.create_run(session, pick, tiny_training)
        with monkeypatch.context() as worker_machine:  # the worker's clock, an hour off
            worker_machine.setattr(runs, "utcnow", lambda: utcnow() + timedelta(seconds=skew_s))
            with database.session() as session:
                runs.mark_taken(session, run.id)
                assert runs.claim_run(session, run.id, "skewed worker", stale_after_s=30)
        with database.session() as session:  # the reaper, on a machine whose clock is right
            assert runs.requeue_stale_runs(session, stale_after_s=30) == []  # alive
            heartbeat = runs.get_run(session, run.id).heartbeat_at
        assert abs((heartbeat - utcnow()).total_seconds()) < 5  # the database's clock, this machine's
        time.sleep(0.3)  # the worker dies: no more heartbeats
        with database.session() as session:
            assert runs.requeue_stale_runs(session, stale_after_s=0.2) == [run.id]
    finally:
        database.dispose()


# -- kinds: the machinery is the same for every learned skill --------------------------------------


class _CountConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    iterations: int = Field(30, ge=1)
    checkpoint_every: int = 10


def _count_train(data, config, *, on_progress, on_checkpoint, should_stop, resume_from):
    """A learner of another kind: its 'weights' are the iteration it reached and the step's name."""
    start = resume_from[0] if resume_from is not None else 0
    for iteration in range(start + 1, config.iterations + 1):
        if should_stop():
            break
        on_progress(iteration, 1.0 / iteration)
        if iteration % config.checkpoint_every == 0:
            on_checkpoint(Checkpoint(iteration, f"{data}:{iteration}".encode(), b"opt"))
    done = iteration
    return TrainingResult(f"{data}:{done}".encode(), b"opt", done, [], start + 1, {"reached": done}, {},
                          stopped=done < config.iterations)


@pytest.fixture
def counting_kind():
    kind = register_kind(RunKind("counting", "a test learner", _CountConfig,
                                 check=lambda session, step: None,
                                 load=lambda session, step: step.action, train=_count_train))
    yield kind
    from server.services import training_kinds
    training_kinds._KINDS.pop("counting")


def test_a_second_kind_uses_the_same_runs_without_touching_the_first(database, pick_demonstration,
                                                                      tiny_training, counting_kind):
    _, move, pick = pick_demonstration(database)
    with database.session() as session:
        grasp = runs.create_run(session, pick, tiny_training).id
        counting = runs.create_run(session, pick, {"iterations": 25}, kind="counting")  # no conflict
        assert counting.kind == "counting" and counting.total_iterations == 25
        counting = counting.id
        with pytest.raises(Conflict, match="already has an active"):
            runs.create_run(session, pick, kind="counting")
        with pytest.raises(ValidationError, match="lr"):
            runs.create_run(session, move, {"lr": 0.1}, kind="counting")
        with pytest.raises(InvalidRequest, match="unknown training kind 'nope'.*counting, graspnet"):
            runs.create_run(session, pick, kind="nope")
    assert runs.execute_run(database.url, counting, "w") == "succeeded"
    done = _run(database, counting)
    assert done.metrics == {"reached": 25} and done.loss_curve[-1] == pytest.approx(1 / 25)
    with database.session() as session:
        assert runs.latest_weights(session, pick, kind="counting") == b"pick:25"
        assert runs.latest_weights(session, pick) is None  # graspnet: still only queued
        assert runs.list_runs(session, kind="counting")[1] == 1
        assert [r.id for r in runs.list_runs(session, pick, kind="graspnet")[0]] == [grasp]
