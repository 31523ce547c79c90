"""Train a pick step's GraspNet on the task queue; follow, list and cancel training runs.
Queued and cancelled runs also go out on ``/api/events`` (``training.*``), and so does their
progress (:mod:`server.services.training_events`)."""

from __future__ import annotations

from fastapi import APIRouter, Request, status

from server.api.deps import IdFilterQuery, LimitQuery, OffsetQuery, SessionDep
from server.errors import Conflict, InvalidRequest, NotFound, check_id
from server.services import demonstrations as store
from server.api.schemas.training import TrainingRunList, TrainingRunOut, TrainRequest
from workers import runs

router = APIRouter(tags=["training"])
RESPONSES = {404: {"description": "unknown demonstration, step or run"},
             409: {"description": "the step already has an active run, or the run is over"},
             422: {"description": "not a pick step, no hover frame, or an invalid config"}}


def _mapped(call, *args):
    try:
        return call(*args)
    except runs.RunNotFound as exc:
        raise NotFound(str(exc)) from None
    except runs.RunRefused as exc:
        raise InvalidRequest(str(exc)) from None
    except runs.RunConflict as exc:
        raise Conflict(str(exc)) from None


@router.post("/demonstrations/{demonstration_id}/steps/{step_id}/train", response_model=TrainingRunOut,
             status_code=status.HTTP_202_ACCEPTED, responses=RESPONSES)
def train_step(demonstration_id: int, step_id: int, session: SessionDep, request: Request,
               body: TrainRequest | None = None) -> TrainingRunOut:
    """Queue a training run for a pick step; a worker picks it up (``cobot serve``'s own, or
    ``cobot worker``)."""
    store.get_step(session, demonstration_id, step_id)  # 404 unless the step is in the demonstration
    session.expunge_all()
    run = _mapped(request.app.state.training.train, session, step_id, body.config if body else None)
    return TrainingRunOut.from_row(run)


@router.get("/training-runs", response_model=TrainingRunList)
def list_training_runs(session: SessionDep, step_id: IdFilterQuery = None,
                       offset: OffsetQuery = 0, limit: LimitQuery = 50) -> TrainingRunList:
    rows, total = runs.list_runs(session, step_id, offset, limit)
    return TrainingRunList(items=[TrainingRunOut.from_row(r) for r in rows], total=total)


@router.get("/training-runs/{run_id}", response_model=TrainingRunOut, responses={404: {"description": "unknown run"}})
def get_training_run(run_id: int, session: SessionDep) -> TrainingRunOut:
    check_id(run_id, "training run")
    return TrainingRunOut.from_row(_mapped(runs.get_run, session, run_id))


@router.post("/training-runs/{run_id}/cancel", response_model=TrainingRunOut, responses=RESPONSES)
def cancel_training_run(run_id: int, session: SessionDep, request: Request) -> TrainingRunOut:
    """Cancel a queued or running run; a running one stops within a second."""
    check_id(run_id, "training run")
    out = TrainingRunOut.from_row(_mapped(runs.cancel_run, session, run_id))
    request.app.state.events.publish("training.cancelled", {"id": out.id, "step_id": out.step_id})
    return out
