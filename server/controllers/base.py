"""The controller interface: a controller executes one step of a demonstration on the robot.

Controllers are chosen per step and can be swapped at runtime (seed 001, section 3.4): the replay
engine asks the registry for a controller by name when a step starts, so a change of a step's
controller takes effect the next time that step runs. Controllers know nothing of the database
or the web: they get plain step data, the robot, a cancellation signal and an event sink.

The contract a new skill plugs into (the shape of ros2_control's controllers and Polymetis'
``forward(state)``):

* **Needs** (:class:`Needs`), declared before a run starts: the actions it runs, the wrist camera
  and its depth, a trained model of a training kind, a tool. The replay engine checks every step's
  needs when the run starts (:func:`unmet_needs`) and refuses the run with a 409 naming what is
  missing, not half-way through.
* **A control law separate from its loop**: a small object whose ``update(observation)`` returns
  a :class:`Twist` to command, :class:`Converged` or :class:`Lost`; the controller's loop only
  observes, updates, commands and waits (see :mod:`server.controllers.grasp_servo`).
* **One registration** in :func:`server.controllers.default_registry`.
"""

from __future__ import annotations

import abc
import enum
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import ClassVar

from server.core.vocabulary import ACTIONS
from sim_backend.robot import Pose, Robot


@dataclass(frozen=True)
class StepTarget:
    """What a controller needs to know about a recorded step."""

    index: int
    """Place of the step in its demonstration (0-based)."""
    action: str
    ee_position: tuple[float, float, float]
    ee_orientation: tuple[float, float, float, float]
    joint_positions: tuple[float, ...]
    gripper_width: float = 0.08
    controller: str | None = None
    step_id: int | None = None

    @property
    def pose(self) -> Pose:
        return Pose(tuple(self.ee_position), tuple(self.ee_orientation))  # type: ignore[arg-type]


class Outcome(str, enum.Enum):
    SUCCEEDED = "succeeded"
    MISSED = "missed"
    """A pick that closed on nothing."""
    REFUSED = "refused"
    """The controller would not start (unreachable target, ...); the robot did not move."""
    FAILED = "failed"
    DROPPED = "dropped"
    """The object a pick had grasped was no longer held when the step came to an end (a move) or
    was about to let it go (a place)."""
    CANCELLED = "cancelled"


@dataclass(frozen=True)
class StepResult:
    outcome: Outcome
    controller: str
    duration: float
    """Robot time the step took, seconds."""
    holding_object: str | None = None
    error: str | None = None
    details: dict = field(default_factory=dict)


@dataclass
class StepContext:
    """Everything a controller may use while it executes ``step``."""

    robot: Robot
    step: StepTarget
    steps: Sequence[StepTarget]
    """The whole demonstration, in order (``steps[step.index] is step``)."""
    cancel: threading.Event = field(default_factory=threading.Event)
    emit: Callable[[dict], None] = lambda event: None
    speed: float = 1.0
    holding: str | None = None
    """The object the run carries since its last successful pick (``None``: nothing, or no pick
    before this step in the run): a move or place step fails as dropped if it is no longer held."""

    @property
    def previous(self) -> StepTarget | None:
        return self.steps[self.step.index - 1] if self.step.index > 0 else None

    @property
    def next(self) -> StepTarget | None:
        return self.steps[self.step.index + 1] if self.step.index + 1 < len(self.steps) else None


@dataclass(frozen=True)
class Needs:
    """What a controller needs before a run starts, checked by the replay engine for every step
    the run will execute (:func:`unmet_needs`)."""

    actions: tuple[str, ...] = ACTIONS
    """The step actions it runs."""
    wrist_camera: bool = False
    depth: bool = False
    """Depth frames from the wrist camera (implies the camera)."""
    model: str | None = None
    """A training kind (:mod:`server.services.training_kinds`) whose trained model the step must
    have, e.g. ``"graspnet"``."""
    model_optional: bool = False
    """A step without the model runs anyway (the controller falls back, and says so)."""
    tool: str | None = None
    """The tool that must be on the flange, e.g. ``"parallel_gripper"``."""


HasModel = Callable[[str, int], bool]
"""``has_model(kind, step_id)``: whether the step has a trained model (a checkpoint) of ``kind``."""


def unmet_needs(needs: Needs, step: StepTarget, robot: Robot, has_model: HasModel) -> list[str]:
    """What ``step`` lacks of ``needs`` on ``robot``, one phrase each ("a trained graspnet model
    (train the step first)"); empty when it can run."""
    missing = []
    if step.action not in needs.actions:
        missing.append(f"a {' or '.join(needs.actions)} step (this one is a {step.action} step)")
    capabilities = robot.capabilities
    if (needs.wrist_camera or needs.depth) and "wrist_camera" not in capabilities:
        missing.append("a wrist camera, which this robot does not have")
    elif needs.depth and "wrist_depth" not in capabilities:
        missing.append("depth from the wrist camera, which this robot's camera does not give")
    if needs.tool is not None and robot.tool != needs.tool:
        missing.append(f"the {needs.tool.replace('_', ' ')} on the flange (the robot has the "
                       f"{robot.tool.replace('_', ' ')})")
    if (needs.model is not None and not needs.model_optional
            and (step.step_id is None or not has_model(needs.model, step.step_id))):
        missing.append(f"a trained {needs.model} model (train the step first, or wait for its first "
                       "checkpoint)")
    return missing


@dataclass(frozen=True)
class Twist:
    """A control law's command: an end-effector velocity for the next control period."""

    linear: tuple[float, float, float]
    """m/s, in ``frame``."""
    angular_z: float
    """rad/s about the approach (z) axis of ``frame``."""
    frame: str = "tool"
    """``"tool"`` (the end effector's frame) or ``"base"``."""


@dataclass(frozen=True)
class Converged:
    """The control law reached its goal; ``details`` says how close."""

    details: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Lost:
    """The control law cannot go on (the object is not in view); ``reason`` says why."""

    reason: str
    details: dict = field(default_factory=dict)


class Controller(abc.ABC):
    """Executes one step. Implementations must return promptly once ``context.cancel`` is set
    (the engine also stops the robot) and must not raise for ordinary failures: they report them
    in the :class:`StepResult`. ``needs`` is checked before a run starts."""

    name: ClassVar[str]
    description: ClassVar[str] = ""
    needs: ClassVar[Needs] = Needs()

    @abc.abstractmethod
    def execute(self, context: StepContext) -> StepResult:
        ...


class UnknownController(LookupError):
    pass


class ControllerRegistry:
    """Controllers by name. Thread-safe; later issues register more without touching the engine."""

    def __init__(self) -> None:
        self._controllers: dict[str, Controller] = {}
        self._lock = threading.Lock()

    def register(self, controller: Controller) -> Controller:
        with self._lock:
            self._controllers[controller.name] = controller
        return controller

    def get(self, name: str) -> Controller:
        with self._lock:
            try:
                return self._controllers[name]
            except KeyError:
                known = ", ".join(sorted(self._controllers))
                raise UnknownController(f"unknown controller {name!r}: use one of {known}") from None

    def names(self) -> list[str]:
        with self._lock:
            return sorted(self._controllers)

    def describe(self) -> dict[str, str]:
        with self._lock:
            return {name: c.description for name, c in sorted(self._controllers.items())}
