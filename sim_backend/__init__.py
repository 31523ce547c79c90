"""Robot abstraction and the simulated Franka Panda workcell. Imports nothing else of ours."""

from sim_backend.robot import (
    CameraFrame,
    GripperResult,
    MotionRefused,
    MotionResult,
    MotionStatus,
    Pose,
    Robot,
    RobotBusy,
    RobotError,
    RobotState,
    UnknownObject,
)

__all__ = [
    "CameraFrame",
    "GripperResult",
    "MotionRefused",
    "MotionResult",
    "MotionStatus",
    "Pose",
    "Robot",
    "RobotBusy",
    "RobotError",
    "RobotState",
    "UnknownObject",
]
