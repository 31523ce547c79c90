"""The words the database, the API, the settings, the controllers and the page share, written
out once: the actions a step can have, the controllers a step may name, which actions each
controller applies to, and the controller each action runs on by default.

The page reads them from ``GET /api/controllers``; a controller added to the registry
(:func:`server.controllers.default_registry`) is added here too (a test checks that the two
agree). Nothing else of ours is imported here, so that the database models and the settings can
use it without loading the controllers.
"""

from __future__ import annotations

from typing import Literal, get_args

Action = Literal["move", "pick", "place"]
"""What a step does: ``move`` goes there, ``pick`` goes there and closes the gripper, ``place``
goes there and opens it."""
ACTIONS: tuple[Action, ...] = get_args(Action)

GripperAction = Literal["open", "close"]
GRIPPER_ACTIONS: dict[Action, GripperAction] = {"pick": "close", "place": "open"}
"""What recording a step of these actions does with the gripper once its pose is taken."""

CONTROLLER_ACTIONS: dict[str, tuple[Action, ...]] = {
    "joint": ACTIONS,
    "cartesian": ACTIONS,
    "smart_grasp": ("pick",),  # it grasps: a pick step only
}
"""The controllers a step or a run may name, and the actions each of them runs."""
CONTROLLER_NAMES: tuple[str, ...] = tuple(CONTROLLER_ACTIONS)

DEFAULT_CONTROLLERS: dict[Action, str] = {"move": "joint", "pick": "smart_grasp", "place": "cartesian"}
"""The controller of a step that neither the run nor the step overrides (``COBOT_DEFAULT_CONTROLLERS``
replaces it)."""


def controller_runs(controller: str, action: str) -> bool:
    """Whether ``controller`` (a known name) runs steps of ``action``."""
    return action in CONTROLLER_ACTIONS[controller]
