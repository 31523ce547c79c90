"""Request and response bodies of the demonstration, step and example endpoints
(:mod:`server.api.routes.demonstrations`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Annotated, Protocol

from pydantic import (
    AfterValidator,
    BaseModel,
    Field,
    FiniteFloat,
    StringConstraints,
    field_validator,
    model_validator,
)

from server.api.schemas.common import (
    Page,
    RequestModel,
    UtcDatetime,
    Vector3,
)
from server.core.text import no_control_characters, no_control_characters_but_whitespace
from server.core.vocabulary import CONTROLLER_NAMES, Action, GripperAction
from server.db.models import Demonstration, Example, Step, StepEdit
from server.geometry import QUATERNION_TOLERANCE

FRAMES_URL = "/api/frames"
MAX_POSITION = 100_000  # far more steps than a demonstration has; keeps numbers sane

Name = Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, max_length=200),
                 AfterValidator(no_control_characters)]
Description = Annotated[str, StringConstraints(max_length=10_000),
                        AfterValidator(no_control_characters_but_whitespace)]
StepPosition = Annotated[int, Field(ge=0, le=MAX_POSITION, description="0-based place in the demonstration")]
UnitQuaternion = Annotated[list[FiniteFloat], Field(
    min_length=4, max_length=4,
    description=f"unit quaternion (x, y, z, w); its norm must be 1 within {QUATERNION_TOLERANCE} "
                "(it is normalized)")]
Joints = Annotated[list[FiniteFloat], Field(min_length=7, max_length=7, description="radians")]


class DemonstrationWithSteps(Protocol):
    """A demonstration with its steps in order (``server.services.demonstrations.DemonstrationDetail``)."""

    demonstration: Demonstration
    steps: Sequence[Step]
    example_counts: Mapping[int, int]
    """Extra examples per step id (steps without any may be missing)."""


def frame_url(frame_id: int | None) -> str | None:
    return f"{FRAMES_URL}/{frame_id}.png" if frame_id is not None else None


def thumbnail_url(frame_id: int | None) -> str | None:
    return f"{FRAMES_URL}/{frame_id}/thumbnail.jpg" if frame_id is not None else None


def _check_controller(value: str | None) -> str | None:
    if value is not None and value not in CONTROLLER_NAMES:
        raise ValueError(f"unknown controller {value!r}: use one of {', '.join(CONTROLLER_NAMES)} "
                         "(or null for the action's default)")
    return value


def _normalize_quaternion(value: list[float] | None) -> list[float] | None:
    if value is None:
        return None
    norm = math.hypot(*value)
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise ValueError(f"must be a unit quaternion (x, y, z, w): its norm is {norm:.4f}, "
                         f"not 1 within {QUATERNION_TOLERANCE}")
    return [v / norm for v in value]


# -- requests ---------------------------------------------------------------------------------


class DemonstrationCreate(RequestModel):
    name: Name
    description: Description = ""


class DemonstrationUpdate(RequestModel):
    """Fields left out stay as they are."""

    name: Name | None = None
    description: Description | None = None

    @model_validator(mode="after")
    def _no_nulls(self) -> DemonstrationUpdate:
        for field in ("name", "description"):
            if field in self.model_fields_set and getattr(self, field) is None:
                raise ValueError(f"{field} cannot be null (leave it out to keep it)")
        return self


class DuplicateRequest(RequestModel):
    name: Name | None = Field(None, description='default: the original\'s name + " (copy)"')


class RecordStepRequest(RequestModel):
    """Record the live robot (pose, joints, gripper, wrist-camera frame) as a new step."""

    action: Action
    position: StepPosition | None = Field(None, description="insert here; default: append")
    controller: str | None = Field(None, description=f"override: one of {', '.join(CONTROLLER_NAMES)}; "
                                                     "null runs the action's default")

    _controller = field_validator("controller")(_check_controller)


class StepUpdate(RequestModel):
    """Fields left out stay as they are. A pose without joints gets its joints by inverse
    kinematics; joints without a pose get their pose by forward kinematics; given both, keeping
    them consistent is the caller's business."""

    action: Action | None = None
    controller: str | None = Field(None, description="null: back to the action's default")
    ee_position: Vector3 | None = Field(None, description="metres, base frame")
    ee_orientation: UnitQuaternion | None = None
    joint_positions: Joints | None = None

    _controller = field_validator("controller")(_check_controller)
    _unit = field_validator("ee_orientation")(_normalize_quaternion)

    @model_validator(mode="after")
    def _no_nulls(self) -> StepUpdate:
        for field in ("action", "ee_position", "ee_orientation", "joint_positions"):
            if field in self.model_fields_set and getattr(self, field) is None:
                raise ValueError(f"{field} cannot be null (leave it out to keep it)")
        return self

    def changes(self) -> dict:
        return self.model_dump(exclude_unset=True)


class MoveStepRequest(RequestModel):
    position: StepPosition


# -- responses --------------------------------------------------------------------------------


class StepOut(BaseModel):
    id: int
    demonstration_id: int
    position: int = Field(description="0-based place in the demonstration")
    action: Action
    controller: str | None = Field(description="override; null runs the action's default")
    ee_position: list[float] = Field(description="metres, base frame")
    ee_orientation: list[float] = Field(description="unit quaternion (x, y, z, w)")
    joint_positions: list[float]
    gripper_width: float = Field(description="metres, when the step was recorded")
    frame_id: int | None
    frame_url: str | None = Field(description="the wrist-camera frame (PNG)")
    thumbnail_url: str | None = Field(description="a small JPEG of the frame")
    example_count: int = Field(description="extra hover examples (pick steps)")
    wants_example: bool = Field(False, description="a replay of this pick missed its object: record "
                                "another example (POST .../examples), which retrains the model")
    created_at: UtcDatetime
    updated_at: UtcDatetime

    @classmethod
    def from_step(cls, step: Step, example_count: int = 0) -> StepOut:
        return cls(id=step.id, demonstration_id=step.demonstration_id, position=step.position,
                   action=step.action, controller=step.controller, ee_position=list(step.ee_position),
                   ee_orientation=list(step.ee_orientation), joint_positions=list(step.joint_positions),
                   gripper_width=step.gripper_width, frame_id=step.frame_id,
                   frame_url=frame_url(step.frame_id), thumbnail_url=thumbnail_url(step.frame_id),
                   example_count=example_count, wants_example=bool(step.wants_example),
                   created_at=step.created_at,
                   updated_at=step.updated_at)


class GripperAfterOut(BaseModel):
    action: GripperAction | None = Field(description="what recording did to the gripper")
    width: float | None = Field(description="metres, after the gripper action")
    holding_object: str | None = Field(description="what the gripper holds now")
    error: str | None = Field(None, description="why the gripper action failed (the step is recorded)")


class RecordedStepOut(StepOut):
    """The step as recorded (the robot's state before any gripper action) and what the gripper
    did and holds afterwards."""

    gripper: GripperAfterOut
    training_run_id: int | None = Field(None, description="the training run queued for this pick "
                                        "step (COBOT_AUTO_TRAIN), if any")


class DemonstrationSummaryOut(BaseModel):
    id: int
    name: str
    description: str
    step_count: int
    created_at: UtcDatetime
    updated_at: UtcDatetime

    @classmethod
    def from_demonstration(cls, demonstration: Demonstration, step_count: int) -> DemonstrationSummaryOut:
        return cls(id=demonstration.id, name=demonstration.name, description=demonstration.description,
                   step_count=step_count, created_at=demonstration.created_at,
                   updated_at=demonstration.updated_at)


class DemonstrationOut(DemonstrationSummaryOut):
    steps: list[StepOut] = Field(description="in order of position")

    @classmethod
    def from_detail(cls, detail: DemonstrationWithSteps) -> DemonstrationOut:
        summary = DemonstrationSummaryOut.from_demonstration(detail.demonstration, len(detail.steps))
        return cls(**summary.model_dump(), steps=[
            StepOut.from_step(step, detail.example_counts.get(step.id, 0)) for step in detail.steps])


class DemonstrationPageOut(Page[DemonstrationSummaryOut]):
    items: list[DemonstrationSummaryOut] = Field(description="newest first")


class ExampleOut(BaseModel):
    id: int
    step_id: int
    ee_position: list[float]
    ee_orientation: list[float]
    joint_positions: list[float]
    frame_id: int
    frame_url: str
    thumbnail_url: str
    created_at: UtcDatetime

    @classmethod
    def from_example(cls, example: Example) -> ExampleOut:
        return cls(id=example.id, step_id=example.step_id, ee_position=list(example.ee_position),
                   ee_orientation=list(example.ee_orientation),
                   joint_positions=list(example.joint_positions), frame_id=example.frame_id,
                   frame_url=frame_url(example.frame_id), thumbnail_url=thumbnail_url(example.frame_id),
                   created_at=example.created_at)


class AddedExampleOut(ExampleOut):
    training_run_id: int | None = Field(None, description="the training run queued for the step "
                                        "with this example (COBOT_AUTO_TRAIN), if any")


# -- undo (/api/demonstrations/{id}/undo) ---------------------------------------------------------


class StepEditOut(BaseModel):
    id: int
    kind: str = Field(description="delete | rerecord | move | example")
    label: str = Field(description="what was done, e.g. 'delete step 3 (pick)'")
    created_at: UtcDatetime

    @classmethod
    def from_row(cls, edit: StepEdit) -> StepEditOut:
        return cls(id=edit.id, kind=edit.kind, label=edit.label, created_at=edit.created_at)


class UndoHistoryOut(BaseModel):
    items: list[StepEditOut] = Field(description="the changes that can be undone, newest first")


class UndoneOut(BaseModel):
    undone: StepEditOut
    remaining: int = Field(description="changes that can still be undone")
    demonstration: DemonstrationOut = Field(description="the demonstration after the undo")
