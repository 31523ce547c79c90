"""The manifest of a demonstration archive (``manifest.json``): a strict schema for what an
import accepts.

Everything here is checked before anything is written: unknown fields, wrong lengths, NaN or
infinity, non-unit quaternions, joints beyond the Panda's limits and positions outside the
workspace are refused with a message that names the field (``steps.2.ee_orientation: ...``).
The tolerances below are small on purpose, but not zero: a pose recorded from the live robot can
sit a hair beyond a limit (a finger pressing on the table, a joint parked at its stop), and an
export of what an operator recorded must always import again.
"""

from __future__ import annotations

import math
from datetime import datetime
from typing import Annotated

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    FiniteFloat,
    StringConstraints,
    field_validator,
    model_validator,
)

from server.core.text import no_control_characters_but_whitespace
from server.core.vocabulary import Action
from server.db.models import as_utc
from server.geometry import QUATERNION_TOLERANCE
from server.services.frames import MAX_FRAME_PIXELS
from sim_backend.kinematics import FINGER_MAX, JOINT_LOWER, JOINT_UPPER, Workspace

FORMAT_NAME = "cobot-demonstration"
FORMAT_VERSION = 1

MAX_STEPS = 1000
MAX_EXAMPLES = 2000  # over all steps
MAX_FRAMES = 2000
MAX_NAME_LENGTH = 200  # Demonstration.name is a String(200)
MAX_DESCRIPTION_LENGTH = 10_000
MAX_CONTROLLER_LENGTH = 40  # Step.controller is a String(40)

JOINT_TOLERANCE = 1e-3  # radians beyond JOINT_LOWER / JOINT_UPPER
POSITION_TOLERANCE = 1e-3  # metres beyond the workspace box
MAX_GRIPPER_WIDTH = 2 * FINGER_MAX
WORKSPACE = Workspace()

SHA256_PATTERN = r"^[0-9a-f]{64}$"


def _unit_quaternion(value: list[float]) -> list[float]:
    norm = math.sqrt(sum(v * v for v in value))
    if abs(norm - 1.0) > QUATERNION_TOLERANCE:
        raise ValueError(f"quaternion (x, y, z, w) must have unit length (within {QUATERNION_TOLERANCE}), "
                         f"its norm is {norm:.6g}")
    return value


def _inside_workspace(value: list[float]) -> list[float]:
    if not WORKSPACE.contains(value, margin=POSITION_TOLERANCE):
        raise ValueError(f"position is outside the workspace: {WORKSPACE.describe_violation(value)}")
    return value


def _within_joint_limits(value: list[float]) -> list[float]:
    problems = [
        f"joint {i + 1} = {q:.4f} rad is outside [{lo:.4f}, {hi:.4f}]"
        for i, (q, lo, hi) in enumerate(zip(value, JOINT_LOWER, JOINT_UPPER, strict=False))
        if not lo - JOINT_TOLERANCE <= q <= hi + JOINT_TOLERANCE
    ]
    if problems:
        raise ValueError("; ".join(problems))
    return value


Sha256 = Annotated[str, StringConstraints(pattern=SHA256_PATTERN)]
Position = Annotated[list[FiniteFloat], Field(min_length=3, max_length=3), AfterValidator(_inside_workspace)]
Orientation = Annotated[list[FiniteFloat], Field(min_length=4, max_length=4),
                        AfterValidator(_unit_quaternion)]
Joints = Annotated[list[FiniteFloat], Field(min_length=7, max_length=7), AfterValidator(_within_joint_limits)]
Timestamp = Annotated[datetime, AfterValidator(as_utc)]


class ManifestModel(BaseModel):
    model_config = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False)


class FrameEntry(ManifestModel):
    sha256: Sha256
    """Also the name of its file: ``frames/<sha256>.png``."""
    width: int = Field(ge=1)
    height: int = Field(ge=1)

    @model_validator(mode="after")
    def _sane_size(self) -> FrameEntry:
        if self.width * self.height > MAX_FRAME_PIXELS:
            raise ValueError(f"a frame of {self.width}x{self.height} pixels is larger than 1920x1080")
        return self


class ExampleEntry(ManifestModel):
    """An extra hover frame (and poses) of a pick step."""

    ee_position: Position
    ee_orientation: Orientation
    joint_positions: Joints
    frame: Sha256
    created_at: Timestamp


class StepEntry(ManifestModel):
    position: int = Field(ge=0)
    """Its place in the demonstration; must equal its index in ``steps``."""
    action: Action
    ee_position: Position
    ee_orientation: Orientation
    joint_positions: Joints
    gripper_width: FiniteFloat = Field(ge=0.0, le=MAX_GRIPPER_WIDTH + POSITION_TOLERANCE)
    controller: Annotated[str, StringConstraints(pattern=r"^[A-Za-z0-9_.:-]+$",
                                                 max_length=MAX_CONTROLLER_LENGTH)] | None
    """Controller override; ``null`` uses the default for the action."""
    frame: Sha256 | None
    examples: list[ExampleEntry] = Field(max_length=MAX_EXAMPLES)
    created_at: Timestamp
    updated_at: Timestamp


class DemonstrationEntry(ManifestModel):
    name: Annotated[str, StringConstraints(min_length=1, max_length=MAX_NAME_LENGTH),
                    AfterValidator(no_control_characters_but_whitespace)]
    description: Annotated[str, StringConstraints(max_length=MAX_DESCRIPTION_LENGTH),
                           AfterValidator(no_control_characters_but_whitespace)]
    created_at: Timestamp
    updated_at: Timestamp

    @field_validator("name")
    @classmethod
    def _not_blank(cls, value: str) -> str:
        if not value.strip():
            raise ValueError("name must not be blank")
        return value


class Manifest(ManifestModel):
    format: str
    version: int
    exported_at: Timestamp
    demonstration: DemonstrationEntry
    steps: list[StepEntry] = Field(max_length=MAX_STEPS)
    frames: list[FrameEntry] = Field(max_length=MAX_FRAMES)

    @field_validator("format")
    @classmethod
    def _known_format(cls, value: str) -> str:
        if value != FORMAT_NAME:
            raise ValueError(f"format must be {FORMAT_NAME!r}, not {value!r}")
        return value

    @field_validator("version")
    @classmethod
    def _known_version(cls, value: int) -> int:
        if value != FORMAT_VERSION:
            raise ValueError(f"format version {value} is not supported "
                             f"(this installation reads version {FORMAT_VERSION})")
        return value


def describe_errors(errors: list[dict]) -> list[dict]:
    """The errors worth reporting: only those of ``format`` and ``version`` if there are any,
    since the fields of another format or version would only confuse the message."""
    about_format = [e for e in errors if tuple(e.get("loc", ()))[:1] in (("format",), ("version",))]
    return about_format or errors


def consistency_problem(manifest: Manifest) -> str | None:
    """What is wrong across the manifest's fields (order, references), or ``None``."""
    for index, step in enumerate(manifest.steps):
        if step.position != index:
            return f"steps.{index}.position is {step.position}; steps must be listed in order from 0"
    if manifest.steps and manifest.steps[0].action == "pick":
        return ("steps.0 is a pick, but a pick needs a step before it (its hover pose): "
                "the first step must be a move")
    examples = sum(len(step.examples) for step in manifest.steps)
    if examples > MAX_EXAMPLES:
        return f"the manifest has {examples} examples; at most {MAX_EXAMPLES} are accepted"
    listed: set[str] = set()
    for index, frame in enumerate(manifest.frames):
        if frame.sha256 in listed:
            return f"frames.{index}: frame {frame.sha256} is listed twice"
        listed.add(frame.sha256)
    used: set[str] = set()
    for index, step in enumerate(manifest.steps):
        references = [(f"steps.{index}.frame", step.frame)] + [
            (f"steps.{index}.examples.{j}.frame", example.frame) for j, example in enumerate(step.examples)]
        for where, sha in references:
            if sha is None:
                continue
            if sha not in listed:
                return f"{where} refers to frame {sha}, which is not in the manifest's frames"
            used.add(sha)
    for frame in manifest.frames:
        if frame.sha256 not in used:
            return f"frame {frame.sha256} is listed but no step or example uses it"
    return None
