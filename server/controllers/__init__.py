"""Controllers that execute the steps of a demonstration, behind one interface and a registry.

``default_registry()`` has the Joint and Cartesian controllers; smart controllers register
themselves there too.
"""

from server.controllers.base import (
    ACTIONS,
    Controller,
    ControllerRegistry,
    Outcome,
    StepContext,
    StepResult,
    StepTarget,
    UnknownController,
)
from server.controllers.motion import CartesianController, JointController

# Which controller runs a step when neither the run nor the step says otherwise.
DEFAULT_CONTROLLERS = {"move": "joint", "pick": "cartesian", "place": "cartesian"}


def default_registry() -> ControllerRegistry:
    registry = ControllerRegistry()
    registry.register(JointController())
    registry.register(CartesianController())
    return registry


def choose_controller(step: StepTarget, run_overrides: dict[int, str] | None = None,
                      defaults: dict[str, str] = DEFAULT_CONTROLLERS) -> str:
    """Per-run override for the step > the step's own override > the default for its action."""
    if run_overrides and step.index in run_overrides:
        return run_overrides[step.index]
    return step.controller or defaults[step.action]


__all__ = [
    "ACTIONS",
    "CartesianController",
    "Controller",
    "ControllerRegistry",
    "DEFAULT_CONTROLLERS",
    "JointController",
    "Outcome",
    "StepContext",
    "StepResult",
    "StepTarget",
    "UnknownController",
    "choose_controller",
    "default_registry",
]
