"""Training runs in the database: create a run for a step, execute it (claim, train, report),
cancel it, find stale ones, and read the latest weights of a step. Plain functions that know
nothing of the task queue, so a test, a queue task or a script can call them alike.

Every run has a *kind* (:mod:`server.services.training_kinds`: ``graspnet`` for the Smart grasp
controller, one per learned skill): the kind says which steps it trains, how its config is
validated, which data it reads and which training function runs; everything here is the same for
every kind. A step has at most one active run per kind.

The TrainingRun row is the truth. A worker claims a run with a conditional UPDATE (only a queued
run, or a running one whose heartbeat is stale, can be claimed), and every later write is
conditional on still owning it: a run that was cancelled or taken over by another worker stops
its old worker at the next heartbeat (every half second).

One clock: every timestamp of a run that a worker or reaper compares (heartbeats, above all) is
taken from the database server (:func:`database_now`), never from the clock of the machine that
writes it, so a worker whose clock runs behind or ahead cannot make a live run look stale, nor a
dead one look alive.

The database may go away for a while (PostgreSQL restarting): a training carries on meanwhile,
writing its heartbeat again as soon as it can; a checkpoint it could not store is skipped (the
next one stores it); its result waits for the database (:data:`RESULT_RETRY_S`). A run whose
worker could not write for longer than the stale time is re-queued once the database is back and
resumes from its last stored checkpoint.

Usage::

    with sessions() as session:
        run = create_run(session, step_id, {"iterations": 200})
    execute_run(database_url, run.id, worker_id="host/1234")
    with sessions() as session:
        weights = latest_weights(session, step_id)      # state_dict bytes, or None
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Mapping
from datetime import datetime, timedelta
from typing import Any

from pydantic import BaseModel
from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from server.db.engine import database_unavailable, make_engine, make_session_factory
from server.db.models import ACTIVE_RUN_STATUSES, Step, TrainingRun, utcnow
from server.errors import Conflict, NotFound
from server.services.training_kinds import DEFAULT_KIND, RunKind, get_kind
from workers.training import Checkpoint

log = logging.getLogger(__name__)

HEARTBEAT_S = 0.5
"""How often a running run writes its progress and heartbeat, and looks for a cancellation."""
STALE_AFTER_S = 30.0
"""A running run whose heartbeat is older than this lost its worker."""
RESULT_RETRY_S = 300.0
"""How long a finished training waits for an unavailable database to store its result. Past
that, the training process gives up: the run goes stale and resumes from its last checkpoint."""


# -- creating, cancelling, reading -------------------------------------------------------------


def database_now(session: Session) -> datetime:
    """Now by the database server's clock, read in the session's current transaction (call it
    inside ``session.begin()``): PostgreSQL's ``now()``, the transaction's start. A SQLite
    database lives on one machine, whose clock is this process's."""
    if session.get_bind().dialect.name == "postgresql":
        return session.scalar(select(func.now()))
    return utcnow()


Config = BaseModel | Mapping[str, Any] | None


def create_run(session: Session, step_id: int, config: Config = None,
               kind: str = DEFAULT_KIND) -> TrainingRun:
    """Queue a training run of ``kind`` for a step (committed when this returns). Raises
    :class:`NotFound`, :class:`InvalidRequest` (the step cannot be trained so, an unknown kind),
    :class:`Conflict` if the step has an active run of that kind, and ``pydantic.ValidationError``
    for a bad config."""
    run, _ = _insert_run(session, step_id, config, get_kind(kind), supersede=False)
    return run


def replace_run(session: Session, step_id: int, config: Config = None,
                kind: str = DEFAULT_KIND) -> tuple[TrainingRun, list[int]]:
    """Queue a training run for a pick step, cancelling its active run in the same transaction
    (new training data, such as an extra example, makes that run's model out of date; its
    worker stops within a second). ``config=None`` takes the config of the step's newest run,
    so that settings an operator chose carry over, or else the defaults. Returns the new run and
    the ids of the runs it cancelled; raises as :func:`create_run` does, except for conflicts."""
    return _insert_run(session, step_id, config, get_kind(kind), supersede=True)


def _insert_run(session: Session, step_id: int, config: Config, kind: RunKind,
                supersede: bool) -> tuple[TrainingRun, list[int]]:
    if config is not None and not isinstance(config, kind.config):
        config = kind.config.model_validate(config if isinstance(config, Mapping) else config.model_dump())
    with session.begin():
        # Lock the step: two requests must not both find "no active run" and both insert.
        step = session.scalar(select(Step).where(Step.id == step_id).with_for_update())
        if step is None:
            raise NotFound(f"step {step_id} does not exist")
        kind.check(session, step)
        now = database_now(session)
        if config is None:
            newest = (session.scalar(select(TrainingRun.config).where(
                TrainingRun.step_id == step_id, TrainingRun.kind == kind.name)
                .order_by(TrainingRun.id.desc()).limit(1)) if supersede else None)
            config = kind.config.model_validate(newest or {})
        active = list(session.scalars(select(TrainingRun.id).where(
            TrainingRun.step_id == step_id, TrainingRun.kind == kind.name,
            TrainingRun.status.in_(ACTIVE_RUN_STATUSES))))
        if active and not supersede:
            raise Conflict(f"step {step_id} already has an active training run ({active[0]}); "
                              "cancel it first or wait for it to finish")
        if active:
            session.execute(update(TrainingRun).where(
                TrainingRun.id.in_(active), TrainingRun.status.in_(ACTIVE_RUN_STATUSES))
                .values(status="cancelled", finished_at=now))
        run = TrainingRun(step_id=step_id, kind=kind.name, status="queued",
                          config=config.model_dump(mode="json"),
                          iteration=0, total_iterations=config.iterations, loss_curve=[], created_at=now)
        session.add(run)
        session.flush()
    return run, active


def get_run(session: Session, run_id: int) -> TrainingRun:
    run = session.get(TrainingRun, run_id)
    if run is None:
        raise NotFound(f"training run {run_id} does not exist")
    return run


def list_runs(session: Session, step_id: int | None = None, offset: int = 0, limit: int = 50,
              kind: str | None = None) -> tuple[list[TrainingRun], int]:
    """Newest first, without the checkpoint bytes being needed by the caller."""
    query = select(TrainingRun)
    count = select(func.count(TrainingRun.id))
    for column, value in ((TrainingRun.step_id, step_id), (TrainingRun.kind, kind)):
        if value is not None:
            query, count = query.where(column == value), count.where(column == value)
    rows = list(session.scalars(query.order_by(TrainingRun.id.desc()).offset(offset).limit(limit)))
    return rows, session.scalar(count) or 0


def cancel_run(session: Session, run_id: int) -> TrainingRun:
    """Mark a queued or running run cancelled; its worker stops within a second.
    :class:`Conflict` if the run is already over."""
    with session.begin():
        now = database_now(session)
        result = session.execute(update(TrainingRun).where(
            TrainingRun.id == run_id, TrainingRun.status.in_(ACTIVE_RUN_STATUSES))
            .values(status="cancelled", finished_at=now))
        run = get_run(session, run_id)
        if result.rowcount == 0:
            raise Conflict(f"training run {run_id} is already {run.status}")
    return run


def latest_weights(session: Session, step_id: int, kind: str = DEFAULT_KIND) -> bytes | None:
    """The newest checkpoint of the step's newest run of ``kind`` that has one (state_dict bytes),
    so its controller can be tried while the model still trains; ``None`` if there is none."""
    return session.scalar(select(TrainingRun.checkpoint).where(
        TrainingRun.step_id == step_id, TrainingRun.kind == kind, TrainingRun.checkpoint.is_not(None))
        .order_by(TrainingRun.id.desc()).limit(1))


def latest_checkpoint(session: Session, step_id: int, kind: str = DEFAULT_KIND) -> tuple[int, int] | None:
    """``(run id, checkpoint iteration)`` of the checkpoint :func:`latest_weights` would return,
    without loading it (to look it up in a cache first); ``None`` if the step has none."""
    row = session.execute(select(TrainingRun.id, TrainingRun.checkpoint_iteration).where(
        TrainingRun.step_id == step_id, TrainingRun.kind == kind, TrainingRun.checkpoint.is_not(None))
        .order_by(TrainingRun.id.desc()).limit(1)).first()
    return (row[0], row[1] or 0) if row is not None else None


def run_checkpoint(session: Session, run_id: int) -> tuple[int, bytes] | None:
    """``(iteration, state_dict bytes)`` of a run's latest checkpoint, read together (a running
    run replaces them as it goes); ``None`` if it has none."""
    row = session.execute(select(TrainingRun.checkpoint_iteration, TrainingRun.checkpoint).where(
        TrainingRun.id == run_id, TrainingRun.checkpoint.is_not(None))).first()
    return (row[0] or 0, row[1]) if row is not None else None


# -- stale runs --------------------------------------------------------------------------------


def requeue_stale_runs(session: Session, stale_after_s: float = STALE_AFTER_S) -> list[int]:
    """Put running runs whose heartbeat is older than ``stale_after_s`` back to queued (their
    worker died); the ids, for the caller to enqueue again. They resume from their checkpoint."""
    with session.begin():
        stale_before = database_now(session) - timedelta(seconds=stale_after_s)
        ids = list(session.scalars(select(TrainingRun.id).where(
            TrainingRun.status == "running", TrainingRun.heartbeat_at < stale_before)))
        if ids:
            session.execute(update(TrainingRun).where(
                TrainingRun.id.in_(ids), TrainingRun.status == "running",
                TrainingRun.heartbeat_at < stale_before).values(status="queued", worker_id=None))
    if ids:
        log.warning("re-queued training runs %s: their workers stopped sending heartbeats", ids)
    return ids


def requeue_lost_runs(session: Session, pending: set[int], stale_after_s: float = STALE_AFTER_S) -> list[int]:
    """Queued runs that no task on the queue stands for (``pending``: the run ids of the tasks
    waiting there): a worker took the task, then died before its training process claimed the
    run. Runs queued, or taken (:func:`mark_taken`), less than ``stale_after_s`` ago are left
    alone: their task may be on its way to the queue, or their training process starting. The
    ids, for the caller to enqueue again (a duplicate task finds the run claimed and ends).
    This is also how a run queued while the task queue was unreachable (Redis restarting) gets
    its task: its row says queued, and no task stands for it."""
    with session.begin():
        stale_before = database_now(session) - timedelta(seconds=stale_after_s)
        ids = [run_id for run_id in session.scalars(select(TrainingRun.id).where(
            TrainingRun.status == "queued",
            func.coalesce(TrainingRun.heartbeat_at, TrainingRun.created_at) < stale_before))
            if run_id not in pending]
    if ids:
        log.warning("re-queued training runs %s: their tasks were taken off the queue, but no "
                    "worker claimed them", ids)
    return ids


def mark_taken(session: Session, run_id: int) -> None:
    """A worker took the run's task off the queue: a heartbeat on the still queued row tells
    :func:`requeue_lost_runs` that it is not lost while the training process starts."""
    with session.begin():
        session.execute(update(TrainingRun).where(TrainingRun.id == run_id, TrainingRun.status == "queued")
                        .values(heartbeat_at=database_now(session)))


def release_run(session: Session, run_id: int, worker_id: str) -> bool:
    """Give a run back to the queue (a worker shutting down): the run this worker owns, or one
    whose task it took but that it had not claimed yet. True if the caller must enqueue it again."""
    with session.begin():
        result = session.execute(update(TrainingRun).where(
            TrainingRun.id == run_id, TrainingRun.worker_id == worker_id,
            TrainingRun.status == "running").values(status="queued", worker_id=None))
        if result.rowcount == 1:
            return True
        return session.scalar(select(TrainingRun.status).where(TrainingRun.id == run_id)) == "queued"


# -- executing ---------------------------------------------------------------------------------


def claim_run(session: Session, run_id: int, worker_id: str, stale_after_s: float = STALE_AFTER_S) -> bool:
    """Atomically take a queued run, or a running one whose worker went silent."""
    with session.begin():
        now = database_now(session)
        result = session.execute(update(TrainingRun).where(
            TrainingRun.id == run_id,
            (TrainingRun.status == "queued")
            | ((TrainingRun.status == "running")
               & (TrainingRun.heartbeat_at < now - timedelta(seconds=stale_after_s))))
            .values(status="running", worker_id=worker_id, heartbeat_at=now, error=None,
                    started_at=func.coalesce(TrainingRun.started_at, now)))
    return result.rowcount == 1


class _Reporter:
    """Writes progress and the heartbeat every ``HEARTBEAT_S`` from a thread of its own, and
    notices when the run is no longer this worker's (cancelled, or taken over)."""

    def __init__(self, sessions, run_id: int, worker_id: str, curve: list[float], start: int,
                 abandon: Callable[[], bool] | None) -> None:
        self.sessions, self.run_id, self.worker_id = sessions, run_id, worker_id
        self.curve = curve             # loss of iterations 1..iteration (appended to by training)
        self.iteration = start
        self.lost = threading.Event()  # the row is no longer ours: stop, write nothing more
        self.abandon = abandon
        self._done = threading.Event()
        self._lock = threading.Lock()  # one write at a time from this worker
        self._thread = threading.Thread(target=self._run, name=f"training-run-{run_id}", daemon=True)

    def __enter__(self) -> _Reporter:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._done.set()
        self._thread.join()

    def _owned(self):
        return update(TrainingRun).where(TrainingRun.id == self.run_id, TrainingRun.status == "running",
                                         TrainingRun.worker_id == self.worker_id)

    def write(self, finish: bool = False, **values) -> bool:
        """A conditional write with the heartbeat (and ``finished_at`` if ``finish``); False (and
        the run marked lost) if the run is not ours anymore. Raises if the database is
        unavailable."""
        if self.lost.is_set():
            return False
        with self._lock, self.sessions() as session, session.begin():
            now = database_now(session)
            if finish:
                values["finished_at"] = now
            result = session.execute(self._owned().values(heartbeat_at=now, **values))
        if result.rowcount != 1:
            log.info("training run %d was cancelled or taken over: stopping", self.run_id)
            self.lost.set()
        return not self.lost.is_set()

    def progress(self) -> dict:
        return {"iteration": self.iteration, "loss_curve": list(self.curve[:self.iteration])}

    def _run(self) -> None:
        unavailable_since = None
        while not self._done.wait(HEARTBEAT_S):
            if self.abandon is not None and self.abandon():
                self.lost.set()
                return
            try:
                if not self.write(**self.progress()):
                    return
            except Exception as exc:  # noqa: BLE001 - try again at the next beat
                if not database_unavailable(exc):
                    log.exception("training run %d: could not write the heartbeat", self.run_id)
                elif unavailable_since is None:  # once per outage: it beats every half second
                    unavailable_since = time.monotonic()
                    log.warning("training run %d: the database is unavailable (%s); training goes "
                                "on, and so do the heartbeats once it is back", self.run_id,
                                type(exc.orig or exc).__name__)
            else:
                if unavailable_since is not None:
                    log.warning("training run %d: the database is back after %.1f s", self.run_id,
                                time.monotonic() - unavailable_since)
                    unavailable_since = None

    def should_stop(self) -> bool:
        return self.lost.is_set() or (self.abandon is not None and self.abandon())


def execute_run(database_url: str, run_id: int, worker_id: str, stale_after_s: float = STALE_AFTER_S,
                abandon: Callable[[], bool] | None = None) -> str | None:
    """Claim run ``run_id`` and train it to the end, resuming from its checkpoint if it has one.
    Returns the run's final status as this worker left it, or ``None`` if the run could not be
    claimed (another worker has it, or it is over). ``abandon()`` returning True stops training
    without touching the row (the worker is going away; the run goes stale and is re-queued)."""
    engine = make_engine(database_url)
    sessions = make_session_factory(engine)
    try:
        with sessions() as session:
            try:
                claimed = claim_run(session, run_id, worker_id, stale_after_s)
            except Exception as exc:
                if not database_unavailable(exc):
                    raise
                log.warning("training run %d not claimed: the database is unavailable (%s); the "
                            "run goes back on the queue once it is back", run_id, type(exc.orig).__name__)
                return None
            if not claimed:
                log.info("training run %d not claimed by %s (taken or over)", run_id, worker_id)
                return None
        try:
            with sessions() as session:
                run = get_run(session, run_id)
                step = session.get(Step, run.step_id)
                kind = get_kind(run.kind)
                data = kind.load(session, step)
                config = kind.config.model_validate(run.config)
                resume = None
                if run.checkpoint is not None and run.optimizer_state is not None:
                    done = run.checkpoint_iteration or 0
                    curve = list(run.loss_curve or [])[:done]
                    resume = (Checkpoint(done, run.checkpoint, run.optimizer_state, tuple(curve))
                              if len(curve) == done else (done, run.checkpoint, run.optimizer_state))
                    log.info("training run %d resumes from its checkpoint at iteration %d", run_id, done)
        except Exception as exc:  # noqa: BLE001 - the run records why it failed
            if database_unavailable(exc):  # not the run's fault: it goes stale and is re-queued
                log.warning("training run %d: the database became unavailable while loading its "
                            "data (%s); the run is re-queued once it is back", run_id,
                            type(exc.orig).__name__)
                return "stopped"
            return _fail(sessions, run_id, worker_id, exc)

        curve = list(resume[3]) if resume is not None and len(resume) == 4 else []
        start = resume[0] if resume is not None else 0
        if len(curve) != start:
            curve = [None] * start  # resumed without a curve: the losses before it are unknown
        with _Reporter(sessions, run_id, worker_id, curve, start, abandon) as reporter:
            def on_progress(iteration: int, loss: float) -> None:
                curve.append(loss)
                reporter.iteration = iteration

            def on_checkpoint(checkpoint: Checkpoint) -> None:
                try:
                    reporter.write(checkpoint=checkpoint.state_dict,
                                   optimizer_state=checkpoint.optimizer_state,
                                   checkpoint_iteration=checkpoint.iteration, **reporter.progress())
                except Exception as exc:
                    if not database_unavailable(exc):
                        raise
                    log.warning("training run %d: checkpoint at iteration %d not stored, the database "
                                "is unavailable; training goes on (the next checkpoint stores it)",
                                run_id, checkpoint.iteration)

            try:
                result = kind.train(data, config, on_progress=on_progress, on_checkpoint=on_checkpoint,
                                    should_stop=reporter.should_stop, resume_from=resume)
            except Exception as exc:  # noqa: BLE001
                return _fail(sessions, run_id, worker_id, exc)
            if result.stopped:
                return "stopped"  # cancelled, taken over, or abandoned: the row says which
            metrics = dict(result.metrics)
            metrics.update({f"train_{k}": v for k, v in result.timings.items()})
            ok = _write_result(reporter, status="succeeded", metrics=metrics, checkpoint=result.state_dict,
                               optimizer_state=result.optimizer_state, checkpoint_iteration=result.iteration,
                               iteration=result.iteration, loss_curve=curve[:result.iteration])
            log.info("training run %d %s after %d iterations", run_id, "succeeded" if ok else "was lost",
                     result.iteration)
            return "succeeded" if ok else "stopped"
    finally:
        engine.dispose()


def _write_result(reporter: _Reporter, **values) -> bool:
    """The run's final write, tried again every heartbeat while the database is unavailable, for
    up to :data:`RESULT_RETRY_S` (or until the run is not this worker's anymore: re-queued as
    stale meanwhile, it resumes elsewhere from its last checkpoint)."""
    deadline = time.monotonic() + RESULT_RETRY_S
    waiting = False
    while True:
        try:
            return reporter.write(finish=True, **values)
        except Exception as exc:
            if not database_unavailable(exc) or time.monotonic() > deadline or reporter.should_stop():
                raise
            if not waiting:
                log.warning("training run %d: trained, waiting for the database to store the result",
                            reporter.run_id)
                waiting = True
            time.sleep(HEARTBEAT_S)


def _fail(sessions, run_id: int, worker_id: str, exc: Exception) -> str:
    log.exception("training run %d failed", run_id)
    message = f"{type(exc).__name__}: {exc}"[:4000]
    with sessions() as session, session.begin():
        now = database_now(session)
        session.execute(update(TrainingRun).where(
            TrainingRun.id == run_id, TrainingRun.worker_id == worker_id, TrainingRun.status == "running")
            .values(status="failed", error=message, finished_at=now, heartbeat_at=now))
    return "failed"
