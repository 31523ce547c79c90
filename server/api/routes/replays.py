"""Replay a demonstration, a range of it, or one step; follow, pause, resume and stop the run.
Progress and step results also go out on ``/api/events``."""

from __future__ import annotations

from fastapi import APIRouter, status

from server.api.deps import IdFilterQuery, LimitQuery, OffsetQuery, ReplayServiceDep
from server.api.schemas.replays import ReplayRequest, ReplayRunList, ReplayRunOut, StepReplayRequest

router = APIRouter(tags=["replay"])
RESPONSES = {404: {"description": "unknown demonstration or step"},
             409: {"description": "the robot is busy, e-stopped, or the run is not running"},
             422: {"description": "empty demonstration, bad range, unknown controller"}}


@router.post("/demonstrations/{demonstration_id}/replay", response_model=ReplayRunOut,
             status_code=status.HTTP_202_ACCEPTED, responses=RESPONSES)
def replay_demonstration(demonstration_id: int, body: ReplayRequest,
                         service: ReplayServiceDep) -> ReplayRunOut:
    run = service.start(demonstration_id, body.first, body.last, speed=body.speed,
                        controllers=body.controllers, controllers_by_position=body.controllers_by_position)
    return ReplayRunOut.from_row(run)


@router.post("/demonstrations/{demonstration_id}/steps/{step_id}/replay", response_model=ReplayRunOut,
             status_code=status.HTTP_202_ACCEPTED, responses=RESPONSES)
def replay_step(demonstration_id: int, step_id: int, body: StepReplayRequest,
                service: ReplayServiceDep) -> ReplayRunOut:
    controllers = {step_id: body.controller} if body.controller else {}
    run = service.start(demonstration_id, step_id=step_id, speed=body.speed, controllers=controllers)
    return ReplayRunOut.from_row(run)


@router.get("/replays", response_model=ReplayRunList)
def list_replays(service: ReplayServiceDep, demonstration_id: IdFilterQuery = None,
                 offset: OffsetQuery = 0, limit: LimitQuery = 50) -> ReplayRunList:
    rows, total = service.list(demonstration_id, offset, limit)
    return ReplayRunList(items=[ReplayRunOut.from_row(r) for r in rows], total=total, offset=offset,
                         limit=limit)


@router.get("/replays/{run_id}", response_model=ReplayRunOut, responses={404: {"description": "unknown run"}})
def get_replay(run_id: int, service: ReplayServiceDep) -> ReplayRunOut:
    return ReplayRunOut.from_row(service.get(run_id))


@router.post("/replays/{run_id}/pause", response_model=ReplayRunOut, responses=RESPONSES)
def pause_replay(run_id: int, service: ReplayServiceDep) -> ReplayRunOut:
    """Halt the arm now; on resume the interrupted step is executed again from where it is."""
    return ReplayRunOut.from_row(service.control(run_id, "pause"))


@router.post("/replays/{run_id}/resume", response_model=ReplayRunOut, responses=RESPONSES)
def resume_replay(run_id: int, service: ReplayServiceDep) -> ReplayRunOut:
    return ReplayRunOut.from_row(service.control(run_id, "resume"))


@router.post("/replays/{run_id}/stop", response_model=ReplayRunOut, responses=RESPONSES)
def stop_replay(run_id: int, service: ReplayServiceDep) -> ReplayRunOut:
    return ReplayRunOut.from_row(service.control(run_id, "stop"))
