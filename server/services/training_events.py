"""Training progress on ``/api/events``. Runs train in worker processes, perhaps on other
machines, that write their progress to the TrainingRun row every half second; this lifespan
task reads the rows about as often, while anyone is subscribed, and publishes

* ``training.progress`` ``{id, step_id, status, iteration, iterations, loss}`` when a run's
  iteration or status changes (and when it is first seen: a subscriber learns where the active
  runs stand), and
* ``training.finished`` ``{id, step_id, status, iteration, iterations, metrics, error}`` once,
  when a run reaches ``succeeded``, ``failed`` or ``cancelled``.

The rows read are the active runs, those seen active last time (to catch the moment they end,
without trusting the clocks of the workers' machines), and those created since (a run may
start and end between two reads). No subscriber, no query; the query runs in a thread.
"""

from __future__ import annotations

import asyncio
import logging
import time
from dataclasses import dataclass
from typing import Any

from sqlalchemy import func, or_, select
from sqlalchemy.orm import Session

from server.db.database import Database
from server.db.models import ACTIVE_RUN_STATUSES, TrainingRun
from server.services.events import EventBus

log = logging.getLogger(__name__)

POLL_S = 0.5
"""How often the rows are read: the workers' heartbeat (``workers.runs.HEARTBEAT_S``)."""


@dataclass(frozen=True)
class RunProgress:
    id: int
    step_id: int
    status: str
    iteration: int
    iterations: int
    loss: float | None
    metrics: dict[str, Any] | None
    error: str | None

    @property
    def active(self) -> bool:
        return self.status in ACTIVE_RUN_STATUSES

    def progress_event(self) -> dict[str, Any]:
        return {"id": self.id, "step_id": self.step_id, "status": self.status,
                "iteration": self.iteration, "iterations": self.iterations, "loss": self.loss}

    def finished_event(self) -> dict[str, Any]:
        return {"id": self.id, "step_id": self.step_id, "status": self.status,
                "iteration": self.iteration, "iterations": self.iterations,
                "metrics": self.metrics, "error": self.error}


class TrainingWatcher:
    """Remembers where each run stood at the last read and turns the next read into events."""

    def __init__(self) -> None:
        self._seen: dict[int, RunProgress] = {}  # active runs at the last read
        self._newest_id: int | None = None       # highest run id at the last read

    def forget(self) -> None:
        """Start afresh (nobody listened for a while)."""
        self._seen.clear()
        self._newest_id = None

    def poll(self, session: Session) -> list[tuple[str, dict[str, Any]]]:
        """Read the runs that matter now and return the events ``(type, data)`` since the last
        call. The first call after :meth:`forget` reports the active runs' progress only."""
        first = self._newest_id is None
        wanted = [TrainingRun.status.in_(ACTIVE_RUN_STATUSES)]
        if self._seen:
            wanted.append(TrainingRun.id.in_(list(self._seen)))
        if not first:
            wanted.append(TrainingRun.id > self._newest_id)
        with session.begin():
            # Before the rows: a run inserted in between is then read now or next time.
            newest = session.scalar(select(func.max(TrainingRun.id))) or 0
            rows = session.execute(select(
                TrainingRun.id, TrainingRun.step_id, TrainingRun.status, TrainingRun.iteration,
                TrainingRun.total_iterations, TrainingRun.loss_curve, TrainingRun.metrics,
                TrainingRun.error).where(or_(*wanted)).order_by(TrainingRun.id)).all()
        events: list[tuple[str, dict[str, Any]]] = []
        seen: dict[int, RunProgress] = {}
        for row in rows:
            run = RunProgress(row.id, row.step_id, row.status, row.iteration, row.total_iterations,
                              _last_loss(row.loss_curve), row.metrics, row.error)
            before = self._seen.get(run.id)
            if before is None or (before.status, before.iteration) != (run.status, run.iteration):
                events.append(("training.progress", run.progress_event()))
            if run.active:
                seen[run.id] = run
            else:
                events.append(("training.finished", run.finished_event()))
        self._seen = seen  # runs seen active and gone now were deleted (with their step)
        self._newest_id = max([newest, self._newest_id or 0, *(row.id for row in rows)])
        return events


def _last_loss(curve: list[float | None] | None) -> float | None:
    return curve[-1] if curve else None


async def publish_training_progress(bus: EventBus, database: Database, period: float = POLL_S) -> None:
    """Publish the training events of :class:`TrainingWatcher` while anyone listens (a lifespan
    task; cancel it to stop)."""
    watcher = TrainingWatcher()
    failing = False

    def poll() -> list[tuple[str, dict[str, Any]]]:
        with database.read_session() as session:
            return watcher.poll(session)

    while True:
        started = time.monotonic()
        if bus.subscriber_count:
            try:
                events = await asyncio.to_thread(poll)
            except Exception as exc:  # noqa: BLE001 - keep going: the database may come back
                if not failing:
                    log.warning("could not read training progress for the event stream: %s", exc)
                failing = True
            else:
                failing = False
                for event_type, data in events:
                    bus.publish(event_type, data)
        else:
            watcher.forget()
        await asyncio.sleep(max(0.0, period - (time.monotonic() - started)))
