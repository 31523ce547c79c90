"""Request and response bodies of the REST API.

Every float of a request must be finite: NaN or infinity is rejected with a 422 that names the
field. Unknown fields are rejected too, so that a typo (``d_x``) never turns into a silent no-op.
"""

from __future__ import annotations

import re
from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import (AfterValidator, BaseModel, ConfigDict, Field, FiniteFloat, StringConstraints,
                      field_validator, model_validator)

from server.db.models import as_utc
from server.geometry import roll_pitch_yaw
from sim_backend.kinematics import FINGER_MAX
from sim_backend.robot import MIN_SPEED, GripperResult, Pose, RobotState, scaled_to_unit_length
from sim_backend.scene import ObjectInfo, ObjectSpec

Vector3 = Annotated[list[FiniteFloat], Field(min_length=3, max_length=3)]
Quaternion = Annotated[list[FiniteFloat], Field(min_length=4, max_length=4,
                                                 description="quaternion (x, y, z, w), not zero; "
                                                             "it is scaled to unit length")]
Range = Annotated[list[FiniteFloat], Field(min_length=2, max_length=2, description="[low, high]")]
Speed = Annotated[FiniteFloat, Field(ge=MIN_SPEED, le=1.0,
                                     description=f"in [{MIN_SPEED:g}, 1]: 1 is the robot's full speed")]
UtcDatetime = Annotated[datetime, AfterValidator(as_utc)]
_CONTROL = re.compile(r"[\x00-\x1f\x7f-\x9f]")
_CONTROL_BUT_WHITESPACE = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x9f]")


def no_control_characters(value: str) -> str:
    """A name: one line of printable text (an archive could not carry it back otherwise)."""
    match = _CONTROL.search(value)
    if match:
        raise ValueError(f"must not contain control characters (found {match.group()!r} at {match.start()})")
    return value


def no_control_characters_but_whitespace(value: str) -> str:
    """A text: line breaks and tabs, but no other control characters."""
    match = _CONTROL_BUT_WHITESPACE.search(value)
    if match:
        raise ValueError(f"must not contain control characters other than tab and line breaks "
                         f"(found {match.group()!r} at {match.start()})")
    return value


def _path_segment(value: str) -> str:
    if "/" in value or value in (".", ".."):
        raise ValueError("an object's name is part of its URL (/api/scene/objects/{name}): it must not "
                         "contain '/' nor be '.' or '..'")
    return value


ObjectName = Annotated[str, StringConstraints(min_length=1, max_length=64),
                       AfterValidator(no_control_characters), AfterValidator(_path_segment)]
"""A timestamp of a response: always with its zone (UTC), as OpenAPI's date-time requires."""
MAX_JOG_STEP = 0.1  # metres per axis
MAX_JOG_YAW = 0.5  # radians
MAX_GRIPPER_WIDTH = 2 * FINGER_MAX


class RequestModel(BaseModel):
    model_config = ConfigDict(allow_inf_nan=False, extra="forbid")


def _unit_quaternion(value: list[float] | None) -> list[float] | None:
    """The quaternion scaled to unit length (whatever the size of its components)."""
    if value is None:
        return None
    unit, norm = scaled_to_unit_length(value)
    if norm < 1e-6:
        raise ValueError("quaternion must not be zero")
    return list(unit)


def _check_range(value: list[float] | None) -> list[float] | None:
    if value is not None and value[0] > value[1]:
        raise ValueError(f"range must be [low, high] with low <= high, got {value}")
    return value


def _plain(value: Any) -> Any:
    """Motion details with numpy scalars and arrays turned into JSON types."""
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if hasattr(value, "tolist"):
        return value.tolist()
    return value


# -- robot ----------------------------------------------------------------------------------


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

    _unit = field_validator("orientation")(_unit_quaternion)


class HomeRequest(SpeedMotionRequest):
    pass


class GripperRequest(MotionRequest):
    action: Literal["open", "close"]
    width: FiniteFloat | None = Field(None, ge=0.0, le=MAX_GRIPPER_WIDTH,
                                      description="opening width in metres (open only; default fully open)")

    @model_validator(mode="after")
    def _width_only_when_opening(self) -> "GripperRequest":
        if self.action == "close" and self.width is not None:
            raise ValueError("width is only used with action 'open'")
        return self


class PoseOut(BaseModel):
    position: list[float]
    orientation: list[float] = Field(description="quaternion (x, y, z, w)")
    rpy: list[float] = Field(description="roll, pitch, yaw (fixed x-y-z axes), radians")

    @classmethod
    def from_pose(cls, pose: Pose) -> "PoseOut":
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
    def from_state(cls, state: RobotState, estop_engaged: bool = False) -> "RobotStateOut":
        return cls(joint_positions=list(state.joint_positions), gripper_width=state.gripper_width,
                   ee_pose=PoseOut.from_pose(state.ee_pose), holding_object=state.holding_object,
                   moving=state.moving, time=state.time, estop_engaged=estop_engaged)

    @classmethod
    def of(cls, service: Any) -> "RobotStateOut":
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
    def from_record(cls, record: Any, state: RobotStateOut | None = None) -> "MotionOut":
        """``record`` is a :class:`server.services.robot.MotionRecord`."""
        result, error = record.result, record.error
        out = cls(motion_id=record.motion_id, kind=record.kind, status=record.status,
                  error=str(error) if error is not None else None, state=state)
        if result is not None:
            out.duration = float(result.duration)
            out.details = _plain(result.details)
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


class HealthOut(BaseModel):
    status: Literal["ok", "degraded"]
    robot_connected: bool
    sim_time: float | None
    renderer: str | None = Field(None, description="camera renderer in use (null until first frame)")
    realtime: bool | None = None


# -- scene ----------------------------------------------------------------------------------


class SceneObjectOut(BaseModel):
    name: str
    kind: str
    description: str
    position: list[float] = Field(description="URDF base frame position")
    orientation: list[float]
    yaw: float
    center: list[float] = Field(description="centre of the geometry's bounding box")
    size: list[float] = Field(description="extent along the object's own axes, metres")
    aabb_min: list[float]
    aabb_max: list[float]

    @classmethod
    def from_info(cls, info: ObjectInfo) -> "SceneObjectOut":
        return cls(name=info.name, kind=info.kind, description=info.description,
                   position=list(info.pose.position), orientation=list(info.pose.orientation),
                   yaw=info.yaw, center=list(info.center), size=list(info.size),
                   aabb_min=list(info.aabb_min), aabb_max=list(info.aabb_max))


class LibraryEntryOut(BaseModel):
    name: str
    description: str
    urdf: str
    scale: float

    @classmethod
    def from_spec(cls, spec: ObjectSpec) -> "LibraryEntryOut":
        return cls(name=spec.name, description=spec.description, urdf=spec.urdf, scale=spec.scale)


class LibraryOut(BaseModel):
    objects: list[LibraryEntryOut]
    presets: list[str]


class AddObjectRequest(RequestModel):
    kind: str = Field(min_length=1, description="library name, or path to a .urdf file")
    name: ObjectName | None = None
    position: Annotated[list[FiniteFloat], Field(min_length=2, max_length=3)] | None = Field(
        None, description="[x, y] (resting on the table) or [x, y, z]; default a random free spot")
    yaw: FiniteFloat = 0.0


class ObjectPoseRequest(RequestModel):
    position: Annotated[list[FiniteFloat], Field(min_length=2, max_length=3)]
    yaw: FiniteFloat | None = None
    orientation: Quaternion | None = None

    _unit = field_validator("orientation")(_unit_quaternion)

    @model_validator(mode="after")
    def _yaw_or_orientation(self) -> "ObjectPoseRequest":
        if self.yaw is not None and self.orientation is not None:
            raise ValueError("give either yaw or orientation, not both")
        return self


class RandomizeRequest(RequestModel):
    x_range: Range | None = None
    y_range: Range | None = None
    yaw_range: Range | None = None
    seed: int | None = Field(None, ge=0)

    _ordered = field_validator("x_range", "y_range", "yaw_range")(_check_range)


class ResetSceneRequest(RequestModel):
    preset: str = "default"
