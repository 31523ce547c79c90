"""Robot state and motion. Motions accept ``wait`` (body or query): with ``wait=false`` the
answer is 202 while the motion runs; poll ``GET /api/robot/motion`` or the state to follow it.
A client that waits for its motion and goes away before it ends (a closed tab in the middle of a
jog, a dropped network) stops the robot."""

import asyncio
import logging
from collections.abc import Callable
from typing import Any

from fastapi import APIRouter, HTTPException, Request, Response, status
from starlette.concurrency import run_in_threadpool

from server.api.deps import RobotServiceDep, WaitQuery, resolve_wait
from server.api.schemas.robot import (
    GripperRequest,
    HomeRequest,
    JogRequest,
    MotionOut,
    MoveJointsRequest,
    MovePoseRequest,
    RobotStateOut,
    SafetyLimitsOut,
    StopOut,
)
from server.services.robot import MotionRecord, RobotService

log = logging.getLogger(__name__)

router = APIRouter(prefix="/robot", tags=["robot"])

FOLLOW_PERIOD_S = 0.05
"""How often a waiting motion request checks whether its motion ended or its client left."""

MOTION_RESPONSES = {
    202: {"model": MotionOut, "description": "accepted, the motion runs (wait=false)"},
    409: {"description": "another motion runs"},
    422: {"description": "invalid or unreachable target; the robot has not moved"},
}


def _answer(record: MotionRecord, service: RobotService, response: Response) -> MotionOut:
    if not record.done:
        response.status_code = status.HTTP_202_ACCEPTED
    return MotionOut.from_record(record, RobotStateOut.of(service))


async def _run(request: Request, service: RobotService, response: Response, wait: bool,
               start: Callable[..., MotionRecord], *args: Any) -> MotionOut:
    """Start a motion with ``start(*args, wait=False)`` (in a thread: planning takes a while) and,
    when the client waits, follow it to its end while watching the connection: if the client
    leaves, the motion is stopped (nobody is there to see where the arm goes)."""
    record = await run_in_threadpool(lambda: start(*args, wait=False))
    if wait:
        while not record.done:
            if await request.is_disconnected():
                log.warning("client left while motion %d (%s) ran: stopping the robot",
                            record.motion_id, record.kind)
                await run_in_threadpool(service.stop)
                break
            await asyncio.sleep(FOLLOW_PERIOD_S)
        if record.done:
            record.future.result()  # a refusal or failure answers as it does for any request
    return _answer(record, service, response)


@router.get("/state", response_model=RobotStateOut)
def get_state(service: RobotServiceDep) -> RobotStateOut:
    return RobotStateOut.of(service)


@router.get("/motion", response_model=MotionOut, responses={404: {"description": "no motion yet"}})
def get_motion(service: RobotServiceDep) -> MotionOut:
    """The running motion, or the last one."""
    record = service.last_motion
    if record is None:
        raise HTTPException(404, "no motion has been run since the server started")
    return MotionOut.from_record(record, RobotStateOut.of(service))


@router.get("/limits", response_model=SafetyLimitsOut)
def get_limits(service: RobotServiceDep) -> SafetyLimitsOut:
    """The limits every motion is checked against, whichever part of the server sends it
    (``COBOT_WORKSPACE_LOWER``, ``COBOT_WORKSPACE_UPPER``, ``COBOT_SPEED_LIMIT``)."""
    return SafetyLimitsOut(**service.limits.as_dict())


@router.post("/jog", response_model=MotionOut, responses=MOTION_RESPONSES)
async def jog(body: JogRequest, service: RobotServiceDep, request: Request, response: Response,
              wait: WaitQuery) -> MotionOut:
    """A small straight-line move (and turn) relative to the current end-effector pose."""
    return await _run(request, service, response, resolve_wait(body.wait, wait), service.jog,
                      (body.dx, body.dy, body.dz), body.dyaw, body.frame, body.speed)


@router.post("/move/joints", response_model=MotionOut, responses=MOTION_RESPONSES)
async def move_joints(body: MoveJointsRequest, service: RobotServiceDep, request: Request,
                      response: Response, wait: WaitQuery) -> MotionOut:
    return await _run(request, service, response, resolve_wait(body.wait, wait), service.move_joints,
                      body.positions, body.speed)


@router.post("/move/pose", response_model=MotionOut, responses=MOTION_RESPONSES)
async def move_pose(body: MovePoseRequest, service: RobotServiceDep, request: Request,
                    response: Response, wait: WaitQuery) -> MotionOut:
    """A straight-line move of the end effector to a pose in the base frame."""
    return await _run(request, service, response, resolve_wait(body.wait, wait), service.move_pose,
                      body.position, body.orientation, body.speed)


@router.post("/home", response_model=MotionOut, responses=MOTION_RESPONSES)
async def home(service: RobotServiceDep, request: Request, response: Response, wait: WaitQuery,
               body: HomeRequest | None = None) -> MotionOut:
    """A joint move to the ready pose."""
    body = body or HomeRequest()
    return await _run(request, service, response, resolve_wait(body.wait, wait), service.home, body.speed)


@router.post("/gripper", response_model=MotionOut, responses=MOTION_RESPONSES)
async def gripper(body: GripperRequest, service: RobotServiceDep, request: Request,
                  response: Response, wait: WaitQuery) -> MotionOut:
    """Open (to a width) or close the gripper; the answer says what it holds."""
    return await _run(request, service, response, resolve_wait(body.wait, wait), service.gripper,
                      body.action, body.width)


@router.post("/stop", response_model=StopOut)
def stop(service: RobotServiceDep) -> StopOut:
    """Halt any motion now and hold position. Never refused while the robot moves."""
    interrupted = service.stop()
    return StopOut(stopped_motion=interrupted.motion_id if interrupted else None,
                   estop_engaged=service.estop_engaged, state=RobotStateOut.of(service))


@router.post("/estop", response_model=StopOut)
def estop(service: RobotServiceDep) -> StopOut:
    """Emergency stop: halt at once from any state (a replay included) and refuse every motion
    until ``POST /api/robot/estop/clear``."""
    interrupted = service.estop()
    return StopOut(stopped_motion=interrupted.motion_id if interrupted else None,
                   estop_engaged=True, state=RobotStateOut.of(service))


@router.post("/estop/clear", response_model=StopOut)
def clear_estop(service: RobotServiceDep) -> StopOut:
    service.clear_estop()
    return StopOut(estop_engaged=False, state=RobotStateOut.of(service))
