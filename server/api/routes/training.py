"""Train a step's model on the task queue; follow, list and cancel training runs. Queued and
cancelled runs also go out on ``/api/events`` (``training.*``), and so does their progress
(:mod:`server.services.training_events`)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, status
from fastapi.exceptions import RequestValidationError
from pydantic import ValidationError

from server.api.deps import IdFilterQuery, LimitQuery, OffsetQuery, SessionDep, TrainingDep
from server.api.schemas.training import TrainingKindOut, TrainingRunList, TrainingRunOut, TrainRequest
from server.services import demonstrations as store
from server.services.training_kinds import get_kind, kind_names

router = APIRouter(tags=["training"])
RESPONSES = {404: {"description": "unknown demonstration, step or run"},
             409: {"description": "the step already has an active run, or the run is over"},
             422: {"description": "the step cannot be trained so, an unknown kind, or an invalid config"}}


@router.get("/training-kinds", response_model=list[TrainingKindOut])
def list_training_kinds() -> list[TrainingKindOut]:
    """What can be trained: one kind per learned skill, with its config's schema and defaults."""
    return [TrainingKindOut(name=name, description=get_kind(name).description,
                            config_schema=get_kind(name).config.model_json_schema()) for name in kind_names()]


@router.post("/demonstrations/{demonstration_id}/steps/{step_id}/train", response_model=TrainingRunOut,
             status_code=status.HTTP_202_ACCEPTED, responses=RESPONSES)
def train_step(demonstration_id: int, step_id: int, session: SessionDep, training: TrainingDep,
               body: TrainRequest | None = None) -> TrainingRunOut:
    """Queue a training run for a step; a worker picks it up (``cobot serve``'s own, or
    ``cobot worker``)."""
    store.get_step(session, demonstration_id, step_id)  # 404 unless the step is in the demonstration
    session.expunge_all()
    body = body or TrainRequest()
    try:  # the kind's own config model: a bad field is named like any other of the body
        config = get_kind(body.kind).config.model_validate(body.config or {})
    except ValidationError as exc:
        raise RequestValidationError([{**e, "loc": ("body", "config", *e["loc"])}
                                      for e in exc.errors()]) from None
    return TrainingRunOut.from_row(training.train(session, step_id, config, body.kind))


@router.get("/training-runs", response_model=TrainingRunList)
def list_training_runs(session: SessionDep, training: TrainingDep, step_id: IdFilterQuery = None,
                       kind: Annotated[str | None,
                                       Query(max_length=32, description="only runs of this kind")] = None,
                       offset: OffsetQuery = 0, limit: LimitQuery = 50) -> TrainingRunList:
    rows, total = training.list(session, step_id, kind, offset, limit)
    return TrainingRunList(items=[TrainingRunOut.from_row(r) for r in rows], total=total, offset=offset,
                           limit=limit)


@router.get("/training-runs/{run_id}", response_model=TrainingRunOut,
            responses={404: {"description": "unknown run"}})
def get_training_run(run_id: int, session: SessionDep, training: TrainingDep) -> TrainingRunOut:
    return TrainingRunOut.from_row(training.get(session, run_id))


@router.post("/training-runs/{run_id}/cancel", response_model=TrainingRunOut, responses=RESPONSES)
def cancel_training_run(run_id: int, session: SessionDep, training: TrainingDep) -> TrainingRunOut:
    """Cancel a queued or running run; a running one stops within a second."""
    return TrainingRunOut.from_row(training.cancel(session, run_id))
