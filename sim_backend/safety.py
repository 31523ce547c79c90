"""Motion safety in one place: :class:`SafeRobot` wraps any :class:`~sim_backend.robot.Robot`
backend and checks every motion command against :class:`SafetyLimits` before the backend sees
it, whichever part of the server sends it (a jog, a replayed step, a closed-loop controller's
twists, the 3D view's gizmo). The server never talks to a backend but through it.

What it enforces:

* **Workspace box** (base frame) for the end effector: the target of every move; every point of
  a joint-space move's path (sampled, since a straight line in joint space is a curve in space);
  twists are cut so that one command cannot carry the end effector out of the box.
* **Joint limits**: joint targets within Franka's documented limits.
* **Speed limit**: every motion's ``speed`` fraction is capped at ``speed_limit`` (a collaborative
  cell may run everything at, say, a quarter of the arm's speed), and twists are scaled down to
  ``speed_limit`` times the linear and angular speed limits.
* **Emergency stop latch**: :meth:`SafeRobot.estop` halts the backend and refuses every motion
  (:class:`EStopEngaged`) until :meth:`SafeRobot.clear_estop`. It takes no lock: nothing a
  motion holds can delay it. A command that passed the check just before the stop is halted
  right after it reaches the backend.

The backend's own checks stay (defence in depth); bad values (NaN, wrong length) are refused
here first, with a message that says what to fix.

:class:`SafeRobot` offers only the :class:`~sim_backend.robot.Robot` interface, each method
either checked (:data:`GUARDED`) or passed to the backend as it is (:data:`PASS_THROUGH`: nothing
there moves the arm), and its own e-stop and limits. Nothing else of a backend shows through it:
a motion method a backend adds later is not reachable through the server until it is written
here with its checks.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np
import pybullet as p

from sim_backend.kinematics import JOINT_LOWER, JOINT_UPPER, READY_POSE, Workspace
from sim_backend.robot import (
    CameraFrame,
    GripperResult,
    Kinematic,
    MotionRefused,
    MotionResult,
    Pose,
    Robot,
    RobotBusy,
    RobotState,
    normalize_quaternion,
    validate_finite,
    validate_speed,
    validate_twist,
)

T = TypeVar("T")

MAX_GRIPPER_WIDTH = 0.08  # metres, both fingers

GUARDED = frozenset({"move_to_joints", "move_to_pose", "set_ee_velocity", "open_gripper", "close_gripper"})
"""The motion commands of :class:`Robot`: :class:`SafeRobot` checks them against its limits and
the e-stop latch before the backend sees them."""
PASS_THROUGH = frozenset({
    "connect", "disconnect", "get_state", "wait", "wait_until_idle", "stop", "capture_frame",
    "config", "connected", "is_moving", "realtime", "renderer_name", "start_renderer", "last_motion_path",
    "capabilities", "tool", "camera_model",
})
"""What else of :class:`Robot` :class:`SafeRobot` hands to the backend unchecked: state, waits,
the camera, the extras, and :meth:`~Robot.stop` (which halts the arm, never moves it)."""


class EStopEngaged(RobotBusy):
    """A motion was asked for while the emergency stop is engaged (409)."""

    def __init__(self, message: str = "the emergency stop is engaged: clear it "
                                      "(POST /api/robot/estop/clear) before moving the robot") -> None:
        super().__init__(message)


@dataclass(frozen=True)
class SafetyLimits:
    """The limits every motion is checked against."""

    workspace: Workspace = field(default_factory=Workspace)
    joint_lower: tuple[float, ...] = tuple(JOINT_LOWER)
    joint_upper: tuple[float, ...] = tuple(JOINT_UPPER)
    speed_limit: float = 1.0
    """Cap on every motion's speed fraction, in (0, 1]."""
    max_linear_speed: float = 0.3
    """Fastest twist at speed 1, m/s (scaled by ``speed_limit``)."""
    max_angular_speed: float = 1.5
    """Fastest turn of a twist at speed 1, rad/s (scaled by ``speed_limit``)."""
    braking_deceleration: float = 1.5
    """How fast the arm brakes a twist once it is no longer commanded, m/s² (the backend's
    acceleration limit): a twist toward the boundary is slowed so that the arm can still stop
    in front of it."""
    joint_path_step: float = 0.05
    """Spacing, radians of the joint that moves most, of the points of a joint-space path whose
    end-effector position is checked against the workspace."""

    def __post_init__(self) -> None:
        if not 0.0 < self.speed_limit <= 1.0:
            raise ValueError(f"speed_limit must be in (0, 1], got {self.speed_limit}")
        lower, upper = self.workspace.lower, self.workspace.upper
        if not all(lo < hi for lo, hi in zip(lower, upper, strict=False)):
            raise ValueError(f"the workspace's lower corner {lower} must be below its upper corner {upper} "
                             "on every axis")

    def as_dict(self) -> dict[str, Any]:
        return {"workspace": {"lower": list(self.workspace.lower), "upper": list(self.workspace.upper)},
                "joint_lower": list(self.joint_lower), "joint_upper": list(self.joint_upper),
                "speed_limit": self.speed_limit, "max_linear_speed": self.max_linear_speed,
                "max_angular_speed": self.max_angular_speed}


class SafeRobot(Robot):
    """``backend`` behind :class:`SafetyLimits` and an emergency-stop latch. It has the
    :class:`Robot` interface only (:data:`GUARDED` and :data:`PASS_THROUGH`), its own e-stop,
    limits and :meth:`home`; whatever else a backend has (scene edits, statistics, a motion
    method of its own) is not reachable through it."""

    def __init__(self, backend: Robot, limits: SafetyLimits | None = None,
                 forward_kinematics: Callable[[Sequence[float]], Pose] | None = None) -> None:
        self.backend = backend
        self.limits = limits or SafetyLimits()
        self._forward = forward_kinematics
        self._estop = threading.Event()

    # -- emergency stop ----------------------------------------------------------------------
    @property
    def estop_engaged(self) -> bool:
        return self._estop.is_set()

    def estop(self) -> None:
        """Halt now and refuse every motion until :meth:`clear_estop`. Never blocks on a motion."""
        self._estop.set()
        self.backend.stop()

    def clear_estop(self) -> None:
        self._estop.clear()

    def _guarded(self, command: Callable[[], T]) -> T:
        """Run a motion command unless the e-stop is engaged; if it was engaged while the
        command went to the backend, halt again (the stop may have come just before the
        command started the motion)."""
        if self._estop.is_set():
            raise EStopEngaged()
        try:
            return command()
        finally:
            if self._estop.is_set():
                self.backend.stop()

    # -- checks ------------------------------------------------------------------------------
    def _speed(self, speed: float) -> float:
        return min(validate_speed(speed), self.limits.speed_limit)

    def _check_joint_limits(self, q: np.ndarray) -> None:
        lower, upper = np.asarray(self.limits.joint_lower), np.asarray(self.limits.joint_upper)
        bad = [f"joint {i + 1} = {v:.3f} rad is outside [{lo:.4f}, {hi:.4f}]"
               for i, (v, lo, hi) in enumerate(zip(q, lower, upper, strict=False)) if not lo <= v <= hi]
        if bad:
            raise MotionRefused("; ".join(bad))

    def _check_in_workspace(self, position: Sequence[float], what: str) -> None:
        workspace = self.limits.workspace
        if not workspace.contains(position):
            raise MotionRefused(f"{what} leaves the workspace: {workspace.describe_violation(position)}")

    def forward_kinematics(self, joint_positions: Sequence[float]) -> Pose:
        """The end-effector pose at ``joint_positions``, as the joint-path check computes it
        (the ``forward_kinematics`` given, else the backend's own: :class:`Kinematic`)."""
        if self._forward is not None:
            return self._forward(joint_positions)
        if not isinstance(self.backend, Kinematic):
            raise TypeError(f"{type(self.backend).__name__} has no forward kinematics: give "
                            "SafeRobot(forward_kinematics=...)")
        return self.backend.forward_kinematics(joint_positions)

    def check_joint_path(self, start: Sequence[float], goal: Sequence[float]) -> None:
        """:class:`MotionRefused` if the end effector leaves the workspace anywhere on the
        straight joint-space line from ``start`` to ``goal`` (how joint moves interpolate)."""
        start_q, goal_q = np.asarray(start, float), np.asarray(goal, float)
        span = float(np.max(np.abs(goal_q - start_q)))
        count = max(1, int(math.ceil(span / self.limits.joint_path_step)))
        for k in range(1, count + 1):
            fraction = k / count
            position = self.forward_kinematics(start_q + fraction * (goal_q - start_q)).position
            if not self.limits.workspace.contains(position):
                where = "the target" if k == count else f"{100 * fraction:.0f}% of the way"
                raise MotionRefused(
                    f"the joint move leaves the workspace at {where}: "
                    f"{self.limits.workspace.describe_violation(position)}; move through an "
                    "intermediate pose or with a Cartesian (straight-line) move")

    def _limited_twist(self, linear: np.ndarray, angular_z: float, frame: str,
                       duration: float) -> tuple[np.ndarray, float]:
        """The twist scaled to the speed limits, with every component toward a face of the
        workspace cut to a speed from which the arm, after ``duration`` at it, can still brake
        before the face: ``v·duration + v²/(2a) <= distance``."""
        limits = self.limits
        max_linear = limits.max_linear_speed * limits.speed_limit
        max_angular = limits.max_angular_speed * limits.speed_limit
        norm = float(np.linalg.norm(linear))
        if norm > max_linear:
            linear = linear * (max_linear / norm)
        angular_z = float(np.clip(angular_z, -max_angular, max_angular))
        pose = self.backend.get_state().ee_pose
        rotation = (np.array(p.getMatrixFromQuaternion(pose.orientation)).reshape(3, 3) if frame == "tool"
                    else np.eye(3))
        velocity = rotation @ linear  # base frame
        position = np.asarray(pose.position, float)
        lower, upper = np.asarray(limits.workspace.lower), np.asarray(limits.workspace.upper)
        room = np.maximum(np.where(velocity > 0, upper - position, position - lower), 0.0)
        a = limits.braking_deceleration
        fastest = a * (np.sqrt(duration**2 + 2.0 * room / a) - duration)
        allowed = np.sign(velocity) * np.minimum(np.abs(velocity), fastest)
        return rotation.T @ allowed, angular_z

    # -- the Robot interface -------------------------------------------------------------------
    def connect(self) -> None:
        self.backend.connect()

    def disconnect(self) -> None:
        self.backend.disconnect()

    def get_state(self) -> RobotState:
        return self.backend.get_state()

    def move_to_joints(self, joint_positions: Sequence[float], speed: float = 1.0) -> MotionResult:
        goal = np.array(validate_finite(joint_positions, "joint positions", 7))
        speed = self._speed(speed)
        self._check_joint_limits(goal)
        self.check_joint_path(self.backend.get_state().joint_positions, goal)
        return self._guarded(lambda: self.backend.move_to_joints(goal.tolist(), speed))

    def move_to_pose(self, pose: Pose, speed: float = 1.0) -> MotionResult:
        position = validate_finite(pose.position, "position", 3)
        orientation = normalize_quaternion(pose.orientation)
        speed = self._speed(speed)
        # The box is convex: a straight line between two points in it stays in it.
        self._check_in_workspace(position, "the target pose")
        target = Pose(tuple(position), orientation)
        return self._guarded(lambda: self.backend.move_to_pose(target, speed))

    def home(self, speed: float = 1.0) -> MotionResult:
        return self.move_to_joints(READY_POSE, speed)

    def set_ee_velocity(self, linear: Sequence[float], angular_z: float = 0.0, frame: str = "base",
                        duration: float = 0.2) -> None:
        linear_v, angular_z, duration = validate_twist(linear, angular_z, frame, duration)
        linear_v, angular_z = self._limited_twist(linear_v, angular_z, frame, duration)
        self._guarded(lambda: self.backend.set_ee_velocity(linear_v.tolist(), angular_z, frame, duration))

    def wait(self, seconds: float) -> None:
        self.backend.wait(seconds)

    def wait_until_idle(self, timeout: float = 30.0) -> bool:
        return self.backend.wait_until_idle(timeout)

    def stop(self) -> None:
        self.backend.stop()

    def open_gripper(self, width: float | None = None) -> GripperResult:
        if width is not None:
            (width,) = validate_finite([width], "gripper width")
            if not 0.0 <= width <= MAX_GRIPPER_WIDTH:
                raise MotionRefused(f"gripper width must be in [0, {MAX_GRIPPER_WIDTH}] m, got {width}")
        return self._guarded(lambda: self.backend.open_gripper(width))

    def close_gripper(self) -> GripperResult:
        return self._guarded(self.backend.close_gripper)

    def capture_frame(self, include_depth: bool = True, **kwargs: Any) -> CameraFrame:
        return self.backend.capture_frame(include_depth=include_depth, **kwargs)

    # -- the extras, passed through ----------------------------------------------------------
    @property
    def config(self) -> Any:  # type: ignore[override]
        return self.backend.config

    @property
    def connected(self) -> bool:
        return self.backend.connected

    @property
    def is_moving(self) -> bool:
        return self.backend.is_moving

    @property
    def realtime(self) -> bool | None:
        return self.backend.realtime

    @property
    def capabilities(self) -> frozenset[str]:
        return self.backend.capabilities

    @property
    def tool(self) -> str:
        return self.backend.tool

    @property
    def camera_model(self) -> Any:
        return self.backend.camera_model

    @property
    def renderer_name(self) -> str | None:
        return self.backend.renderer_name

    def start_renderer(self) -> None:
        self.backend.start_renderer()

    def last_motion_path(self) -> list[tuple[float, tuple[float, float, float]]]:
        return self.backend.last_motion_path()
