"""SafeRobot shows the Robot interface only: each of its methods is checked or passed through by
name, so that a motion method a backend has (or gains later) cannot bypass the safety checks.
The checks themselves, on a simulated Panda: tests/server/test_motion_safety.py."""

from __future__ import annotations

import inspect
from collections.abc import Sequence

import pytest

from sim_backend.kinematics import READY_POSE
from sim_backend.robot import (
    CameraFrame,
    GripperResult,
    MotionResult,
    MotionStatus,
    Pose,
    Robot,
    RobotState,
)
from sim_backend.safety import GUARDED, PASS_THROUGH, EStopEngaged, SafeRobot

SAFETY_OWN = {"backend", "limits", "estop", "clear_estop", "estop_engaged", "home", "forward_kinematics",
              "check_joint_path"}
"""What SafeRobot adds to the Robot interface: its e-stop, its limits and checks, and ``home``
(a guarded joint move)."""

DONE = MotionResult(MotionStatus.COMPLETED, 0.0)


class FakeArm(Robot):
    """A backend that records which of its methods were called and never moves."""

    config = {"camera": "wrist"}

    def __init__(self) -> None:
        self.calls: list[str] = []

    def connect(self) -> None:
        self.calls.append("connect")

    def disconnect(self) -> None:
        self.calls.append("disconnect")

    def get_state(self) -> RobotState:
        return RobotState(tuple(READY_POSE), 0.08, Pose((0.3, 0.0, 0.5), (1.0, 0.0, 0.0, 0.0)),
                          holding_object=None, moving=False, time=1.5)

    def move_to_joints(self, joint_positions: Sequence[float], speed: float = 1.0) -> MotionResult:
        self.calls.append("move_to_joints")
        return DONE

    def move_to_pose(self, pose: Pose, speed: float = 1.0) -> MotionResult:
        self.calls.append("move_to_pose")
        return DONE

    def set_ee_velocity(self, linear, angular_z: float = 0.0, frame: str = "base",
                        duration: float = 0.2) -> None:
        self.calls.append("set_ee_velocity")

    def wait(self, seconds: float) -> None:
        self.calls.append("wait")

    def wait_until_idle(self, timeout: float = 30.0) -> bool:
        return True

    def stop(self) -> None:
        self.calls.append("stop")

    def open_gripper(self, width: float | None = None) -> GripperResult:
        self.calls.append("open_gripper")
        return GripperResult(MotionStatus.COMPLETED, 0.0, width=0.08)

    def close_gripper(self) -> GripperResult:
        self.calls.append("close_gripper")
        return GripperResult(MotionStatus.COMPLETED, 0.0, width=0.0)

    def capture_frame(self, include_depth: bool = True) -> CameraFrame:
        raise NotImplementedError

    def forward_kinematics(self, joint_positions: Sequence[float]) -> Pose:
        return Pose((0.3, 0.0, 0.5))


class FastArm(FakeArm):
    """A backend that gained motion methods of its own, which no check knows of."""

    def move_along_spline(self, points, speed: float = 1.0) -> MotionResult:
        self.calls.append("move_along_spline")
        return DONE

    def jump_to(self, pose: Pose) -> MotionResult:
        self.calls.append("jump_to")
        return DONE

    @property
    def renderer_name(self) -> str | None:
        return "tiny"

    def last_motion_path(self):
        return [(1.0, (0.3, 0.0, 0.5))]


def _public(cls: type) -> set[str]:
    return {name for name in dir(cls) if not name.startswith("_")}


def test_every_public_member_of_the_robot_interface_is_guarded_or_passed_through_by_name():
    interface = _public(Robot)
    assert not GUARDED & PASS_THROUGH
    named = GUARDED | PASS_THROUGH
    assert interface == named, f"not named: {interface - named}; not in the interface: {named - interface}"
    for name in interface:  # each written out in SafeRobot, none inherited from the interface's defaults
        assert name in vars(SafeRobot), f"SafeRobot inherits {name} instead of guarding or passing it on"
    assert not getattr(SafeRobot, "__abstractmethods__", None)


def test_safe_robot_shows_nothing_but_the_interface_and_its_own_safety():
    assert "__getattr__" not in vars(SafeRobot) and "__getattribute__" not in vars(SafeRobot)
    assert _public(SafeRobot(FastArm())) == GUARDED | PASS_THROUGH | SAFETY_OWN


def test_a_motion_method_a_backend_adds_is_not_reachable_through_safe_robot():
    backend = FastArm()
    safe = SafeRobot(backend)
    for name in ("move_along_spline", "jump_to"):
        with pytest.raises(AttributeError):
            getattr(safe, name)
    assert not {"move_along_spline", "jump_to"} & set(backend.calls)


def test_the_guarded_methods_are_refused_while_the_estop_is_engaged():
    backend = FakeArm()
    safe = SafeRobot(backend)
    safe.estop()
    commands = {"move_to_joints": lambda: safe.move_to_joints(READY_POSE),
                "move_to_pose": lambda: safe.move_to_pose(Pose((0.4, 0.0, 0.3), (1.0, 0.0, 0.0, 0.0))),
                "set_ee_velocity": lambda: safe.set_ee_velocity((0.01, 0.0, 0.0)),
                "open_gripper": safe.open_gripper, "close_gripper": safe.close_gripper,
                "home": safe.home}
    assert set(commands) == GUARDED | {"home"}
    for command in commands.values():
        with pytest.raises(EStopEngaged):
            command()
    assert backend.calls == ["stop"]  # the e-stop's own halt, nothing else
    safe.clear_estop()
    safe.move_to_pose(Pose((0.4, 0.0, 0.3), (1.0, 0.0, 0.0, 0.0)))
    assert backend.calls[-1] == "move_to_pose"


def test_the_extras_pass_through_to_the_backend_or_keep_the_interfaces_defaults():
    fast = SafeRobot(FastArm())
    assert fast.renderer_name == "tiny" and fast.last_motion_path() == [(1.0, (0.3, 0.0, 0.5))]
    assert fast.config == {"camera": "wrist"}
    plain = SafeRobot(FakeArm())  # a backend without extras: the Robot interface's defaults
    assert plain.renderer_name is None and plain.realtime is None and plain.connected
    assert not plain.is_moving
    assert plain.last_motion_path() == [(1.5, (0.3, 0.0, 0.5))]  # where it is now
    plain.start_renderer()  # nothing to start


def test_pass_through_methods_take_the_interfaces_arguments():
    for name in PASS_THROUGH | GUARDED:
        ours, theirs = getattr(SafeRobot, name), getattr(Robot, name)
        if callable(ours) and not isinstance(ours, property):
            wanted = list(inspect.signature(theirs).parameters)
            assert list(inspect.signature(ours).parameters)[:len(wanted)] == wanted, name
