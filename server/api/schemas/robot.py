"""Request and response bodies of the robot endpoints (:mod:`server.api.routes.robot`): jogs,
moves, the gripper, the state, the safety limits and stops."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, Field, FiniteFloat, field_validator, model_validator

from server.api.schemas.common import Quaternion, RequestModel, Speed, Vector3, plain, unit_quaternion
from server.core.vocabulary import GripperAction
from server.geometry import roll_pitch_yaw
from sim_backend.kinematics import FINGER_MAX
from sim_backend.robot import GripperResult, Pose, RobotState

MAX_JOG_STEP = 0.1  # metres per axis
MAX_JOG_YAW = 0.5  # radians
MAX_GRIPPER_WIDTH = 2 * FINGER_MAX


class MotionRequest(RequestModel):
    wait: bool | None = Field(
        None, description="false: answer 202 as soon as the motion runs (also a query parameter)"
    )


class SpeedMotionRequest(MotionRequest):
    speed: Speed = 1.0


class JogRequest(SpeedMotionRequest):
    """A small relative Cartesian move from the current end-effector pose."""

    dx: FiniteFloat = Field(0.0, ge=-MAX_JOG_STEP, le=MAX_JOG_STEP, description="metres")
    dy: FiniteFloat = Field(0.0, ge=-MAX_JOG_STEP, le=MAX_JOG_STEP, description="metres")
    dz: FiniteFloat = Field(0.0, ge=-MAX_JOG_STEP, le=MAX_JOG_STEP, description="metres")
    dyaw: FiniteFloat = Field(0.0, ge=-MAX_JOG_YAW, le=MAX_JOG_YAW, description="radians")
    frame: Literal["base", "tool"] = Field(
        "base",
        description="base: translate in the base frame, rotate about the vertical axis; "
                    "tool: translate in the end-effector frame, rotate about the approach axis",
    )


class MoveJointsRequest(SpeedMotionRequest):
    positions: Annotated[list[FiniteFloat], Field(min_length=7, max_length=7, description="radians")]


class MovePoseRequest(SpeedMotionRequest):
    position: Vector3
    orientation: Quaternion | None = Field(None, description="default: keep the current one")

    _unit = field_validator("orientation")(unit_quaternion)


class HomeRequest(SpeedMotionRequest):
    pass


class GripperRequest(MotionRequest):
    action: GripperAction
    width: FiniteFloat | None = Field(None, ge=0.0, le=MAX_GRIPPER_WIDTH,
                                      description="opening width in metres (open only; default fully open)")

    @model_validator(mode="after")
    def _width_only_when_opening(self) -> GripperRequest:
        if self.action == "close" and self.width is not None:
            raise ValueError("width is only used with action 'open'")
        return self


class PoseOut(BaseModel):
    position: list[float]
    orientation: list[float] = Field(description="quaternion (x, y, z, w)")
    rpy: list[float] = Field(description="roll, pitch, yaw (fixed x-y-z axes), radians")

    @classmethod
    def from_pose(cls, pose: Pose) -> PoseOut:
        return cls(position=list(pose.position), orientation=list(pose.orientation),
                   rpy=list(roll_pitch_yaw(pose.orientation)))


class RobotStateOut(BaseModel):
    joint_positions: list[float]
    gripper_width: float
    ee_pose: PoseOut
    holding_object: str | None
    moving: bool
    time: float = Field(description="robot clock (simulated time), seconds")
    estop_engaged: bool = Field(False, description="the emergency stop is engaged: every motion "
                                "is refused until POST /api/robot/estop/clear")

    @classmethod
    def from_state(cls, state: RobotState, estop_engaged: bool = False) -> RobotStateOut:
        return cls(joint_positions=list(state.joint_positions), gripper_width=state.gripper_width,
                   ee_pose=PoseOut.from_pose(state.ee_pose), holding_object=state.holding_object,
                   moving=state.moving, time=state.time, estop_engaged=estop_engaged)

    @classmethod
    def of(cls, service: Any) -> RobotStateOut:
        """The state of a :class:`server.services.robot.RobotService`'s robot now, with its e-stop."""
        return cls.from_state(service.state(), service.estop_engaged)


class MotionOut(BaseModel):
    motion_id: int
    kind: str
    status: Literal["running", "completed", "stopped", "timeout", "refused", "failed"]
    duration: float | None = Field(None, description="robot-clock seconds the motion took")
    details: dict[str, Any] = {}
    error: str | None = None
    width: float | None = Field(None, description="gripper motions: final width")
    holding_object: str | None = None
    state: RobotStateOut | None = Field(None, description="robot state when this answer was made")

    @classmethod
    def from_record(cls, record: Any, state: RobotStateOut | None = None) -> MotionOut:
        """``record`` is a :class:`server.services.robot.MotionRecord`."""
        result, error = record.result, record.error
        out = cls(motion_id=record.motion_id, kind=record.kind, status=record.status,
                  error=str(error) if error is not None else None, state=state)
        if result is not None:
            out.duration = float(result.duration)
            out.details = plain(result.details)
            if isinstance(result, GripperResult):
                out.width, out.holding_object = float(result.width), result.holding_object
        return out


class WorkspaceOut(BaseModel):
    lower: list[float] = Field(description="x, y, z metres, base frame")
    upper: list[float]


class SafetyLimitsOut(BaseModel):
    """What every motion is checked against (:mod:`sim_backend.safety`)."""

    workspace: WorkspaceOut = Field(description="box the end effector stays in")
    joint_lower: list[float] = Field(description="radians")
    joint_upper: list[float]
    speed_limit: float = Field(description="cap on every motion's speed fraction")
    max_linear_speed: float = Field(description="fastest twist at speed 1, m/s")
    max_angular_speed: float = Field(description="fastest twist turn at speed 1, rad/s")


class StopOut(BaseModel):
    stopped_motion: int | None = Field(None, description="id of the motion that was interrupted")
    estop_engaged: bool = Field(False, description="motion is refused until the e-stop is cleared")
    state: RobotStateOut
