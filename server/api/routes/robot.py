"""Robot state and motion. Motions accept ``wait`` (body or query): with ``wait=false`` the
answer is 202 while the motion runs; poll ``GET /api/robot/motion`` or the state to follow it."""

from fastapi import APIRouter, HTTPException, Response, status

from server.api.deps import RobotServiceDep, WaitQuery, resolve_wait
from server.schemas import (
    GripperRequest,
    HomeRequest,
    JogRequest,
    MotionOut,
    MoveJointsRequest,
    MovePoseRequest,
    RobotStateOut,
    StopOut,
)
from server.services.robot import MotionRecord, RobotService

router = APIRouter(prefix="/robot", tags=["robot"])

MOTION_RESPONSES = {
    202: {"model": MotionOut, "description": "accepted, the motion runs (wait=false)"},
    409: {"description": "another motion runs"},
    422: {"description": "invalid or unreachable target; the robot has not moved"},
}


def _answer(record: MotionRecord, service: RobotService, response: Response) -> MotionOut:
    if not record.done:
        response.status_code = status.HTTP_202_ACCEPTED
    return MotionOut.from_record(record, RobotStateOut.of(service))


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


@router.post("/jog", response_model=MotionOut, responses=MOTION_RESPONSES)
def jog(body: JogRequest, service: RobotServiceDep, response: Response, wait: WaitQuery) -> MotionOut:
    """A small straight-line move (and turn) relative to the current end-effector pose."""
    record = service.jog((body.dx, body.dy, body.dz), body.dyaw, body.frame, body.speed,
                         resolve_wait(body.wait, wait))
    return _answer(record, service, response)


@router.post("/move/joints", response_model=MotionOut, responses=MOTION_RESPONSES)
def move_joints(body: MoveJointsRequest, service: RobotServiceDep, response: Response,
                wait: WaitQuery) -> MotionOut:
    record = service.move_joints(body.positions, body.speed, resolve_wait(body.wait, wait))
    return _answer(record, service, response)


@router.post("/move/pose", response_model=MotionOut, responses=MOTION_RESPONSES)
def move_pose(body: MovePoseRequest, service: RobotServiceDep, response: Response,
              wait: WaitQuery) -> MotionOut:
    """A straight-line move of the end effector to a pose in the base frame."""
    record = service.move_pose(body.position, body.orientation, body.speed,
                               resolve_wait(body.wait, wait))
    return _answer(record, service, response)


@router.post("/home", response_model=MotionOut, responses=MOTION_RESPONSES)
def home(service: RobotServiceDep, response: Response, wait: WaitQuery,
         body: HomeRequest | None = None) -> MotionOut:
    """A joint move to the ready pose."""
    body = body or HomeRequest()
    record = service.home(body.speed, resolve_wait(body.wait, wait))
    return _answer(record, service, response)


@router.post("/gripper", response_model=MotionOut, responses=MOTION_RESPONSES)
def gripper(body: GripperRequest, service: RobotServiceDep, response: Response,
            wait: WaitQuery) -> MotionOut:
    """Open (to a width) or close the gripper; the answer says what it holds."""
    record = service.gripper(body.action, body.width, resolve_wait(body.wait, wait))
    return _answer(record, service, response)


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
