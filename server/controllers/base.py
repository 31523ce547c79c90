"""The controller interface: a controller executes one step of a demonstration on the robot.

Controllers are chosen per step and can be swapped at runtime (seed 001, section 3.4): the replay
engine asks the registry for a controller by name when a step starts, so a change of a step's
controller takes effect the next time that step runs. Controllers know nothing of the database
or the web: they get plain step data, the robot, a cancellation signal and an event sink.
"""

from __future__ import annotations

import abc
import enum
import threading
from dataclasses import dataclass, field
from typing import Callable, ClassVar, Sequence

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

    @property
    def previous(self) -> StepTarget | None:
        return self.steps[self.step.index - 1] if self.step.index > 0 else None

    @property
    def next(self) -> StepTarget | None:
        return self.steps[self.step.index + 1] if self.step.index + 1 < len(self.steps) else None


class Controller(abc.ABC):
    """Executes one step. Implementations must return promptly once ``context.cancel`` is set
    (the engine also stops the robot) and must not raise for ordinary failures: they report them
    in the :class:`StepResult`."""

    name: ClassVar[str]
    description: ClassVar[str] = ""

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
