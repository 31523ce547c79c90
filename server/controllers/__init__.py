"""Controllers that execute the steps of a demonstration, behind one interface and a registry.

``default_registry(models)`` has the Joint, Cartesian and Smart grasp controllers; the Smart grasp
controller gets the steps' trained models from ``models`` (``step_id -> GraspModel | None``), and
replays a pick step without one with the Cartesian controller, saying so in the result.
"""

from server.controllers.base import (
    Controller,
    ControllerRegistry,
    HasModel,
    Needs,
    Outcome,
    StepContext,
    StepResult,
    StepTarget,
    UnknownController,
    unmet_needs,
)
from server.controllers.grasp_servo import ServoConfig
from server.controllers.motion import CartesianController, JointController
from server.controllers.smart_grasp import GraspModel, ModelSource, SmartGraspController
from server.core.vocabulary import ACTIONS, DEFAULT_CONTROLLERS


def no_models(step_id: int) -> None:
    """A model source without models: every pick falls back to the Cartesian controller."""
    return None


def default_registry(models: ModelSource = no_models, servo: ServoConfig | None = None) -> ControllerRegistry:
    """Every controller of :data:`server.core.vocabulary.CONTROLLER_NAMES`."""
    registry = ControllerRegistry()
    registry.register(JointController())
    cartesian = registry.register(CartesianController())
    registry.register(SmartGraspController(models, servo, fallback=cartesian))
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
    "GraspModel",
    "HasModel",
    "JointController",
    "Needs",
    "ModelSource",
    "ServoConfig",
    "SmartGraspController",
    "Outcome",
    "StepContext",
    "StepResult",
    "StepTarget",
    "UnknownController",
    "choose_controller",
    "default_registry",
    "unmet_needs",
]
