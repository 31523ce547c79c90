"""Training runs as the API and the recording service use them: queue one (on request, or
automatically when a pick step gets new training data), list, read and cancel them. The rows and
their bookkeeping are :mod:`server.services.training_runs`; the queue carries run ids.

Usage::

    training = TrainingService(database, queue, events, auto_train=True)
    training.train(session, step_id, {"iterations": 200})   # on request: Conflict if active
    training.retrain(step_id)                                # new data: supersedes; never raises
    training.cancel(session, run_id)
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

from pydantic import BaseModel, ValidationError
from sqlalchemy.orm import Session

from server.api.schemas.training import TrainingRunOut
from server.db.database import Database
from server.db.models import TrainingRun
from server.errors import InvalidRequest, check_id, describe_validation_errors
from server.services import training_runs as runs
from server.services.events import EventBus
from server.services.training_kinds import DEFAULT_KIND, get_kind
from workers.queue import TrainingQueue

log = logging.getLogger(__name__)


class TrainingService:
    """Queues training runs: the row first (the truth about a run), then the task on the queue,
    then ``training.queued`` on the event stream (``training.cancelled`` for runs it supersedes
    or cancels). A queue that cannot be reached (Redis down) fails nothing: the run is queued in
    the database, and a consumer's reaper puts its task on the queue once the queue is back."""

    def __init__(self, database: Database, queue: TrainingQueue, events: EventBus, auto_train: bool) -> None:
        self.database = database
        self.queue = queue
        self.events = events
        self.auto_train = auto_train

    def train(self, session: Session, step_id: int, config: BaseModel | Mapping[str, Any] | None = None,
              kind: str = DEFAULT_KIND) -> TrainingRun:
        """Queue a run on request. :class:`NotFound`, :class:`InvalidRequest` (the step cannot be
        trained so, a bad config or kind), :class:`Conflict` if the step has an active run of the
        kind: the operator decides, not us."""
        try:
            model = get_kind(kind).config
            config = config if isinstance(config, model) else model.model_validate(config or {})
        except ValidationError as exc:
            errors = [{**e, "loc": ("config", *e.get("loc", ()))} for e in exc.errors()]
            raise InvalidRequest(describe_validation_errors(errors)) from None
        run = runs.create_run(session, step_id, config, kind)
        self._enqueue(run)
        return run

    def retrain(self, step_id: int, kind: str = DEFAULT_KIND) -> TrainingRun | None:
        """Queue a run because ``step_id`` has new training data (recorded, or an example added),
        if auto-train is on. A run still active for the step is cancelled, as it learns from
        out-of-date data; the new run takes its config. Never raises: the data is stored whatever
        happens here, so a failure is logged and ``None`` returned."""
        if not self.auto_train:
            return None
        try:
            with self.database.session() as session:
                run, superseded = runs.replace_run(session, step_id, kind=kind)
                for run_id in superseded:
                    log.info("training run %d of step %d superseded by run %d", run_id, step_id, run.id)
                    self.events.publish("training.cancelled", {"id": run_id, "step_id": step_id,
                                                               "superseded_by": run.id})
                self._enqueue(run)
            return run
        except InvalidRequest as exc:  # e.g. a pick recorded with no hover frame before it
            log.info("not training step %d automatically: %s", step_id, exc)
        except Exception:  # noqa: BLE001 - recording must not fail because of training
            log.exception("could not queue a training run for step %d automatically; train it "
                          "with POST /api/demonstrations/{id}/steps/%d/train", step_id, step_id)
        return None

    def list(self, session: Session, step_id: int | None = None, kind: str | None = None,
             offset: int = 0, limit: int = 50) -> tuple[list[TrainingRun], int]:
        """Newest first, and how many there are in all."""
        if kind is not None:
            get_kind(kind)
        return runs.list_runs(session, step_id, offset, limit, kind)

    def get(self, session: Session, run_id: int) -> TrainingRun:
        check_id(run_id, "training run")
        return runs.get_run(session, run_id)

    def cancel(self, session: Session, run_id: int) -> TrainingRun:
        """Cancel a queued or running run (a running one stops within a second); :class:`Conflict`
        if it is over."""
        check_id(run_id, "training run")
        run = runs.cancel_run(session, run_id)
        self.events.publish("training.cancelled", {"id": run.id, "step_id": run.step_id})
        return run

    def _enqueue(self, run: TrainingRun) -> None:
        try:
            self.queue.enqueue(run.id)
        except Exception as exc:  # noqa: BLE001 - e.g. Redis restarting: the run is queued all the same
            # The row is the truth: the run stays queued, and once the queue is back a consumer's
            # reaper finds a queued run that no task stands for and puts it on the queue
            # (training_runs.requeue_lost_runs, after COBOT_TRAINING_STALE_AFTER_S).
            log.warning("training run %d is queued, but its task could not be put on the training "
                        "queue (%s: %s): it goes on the queue once the queue is reachable again",
                        run.id, type(exc).__name__, exc)
        out = TrainingRunOut.from_row(run)
        self.events.publish("training.queued", out.model_dump(mode="json", exclude={"loss_curve"}))
