"""The robot abstraction every backend implements.

Frames and units, everywhere in this module:

* Positions are metres, angles radians, durations seconds.
* Poses are expressed in the robot *base frame* (``panda_link0``): ``x`` forward, ``y`` left,
  ``z`` up. Orientations are unit quaternions in ``(x, y, z, w)`` order.
* The end-effector (EE) frame is the grasp point between the fingertips (``panda_grasptarget``):
  its ``z`` axis is the approach axis (pointing out of the hand, down for a top-down grasp) and the
  fingers close along its ``y`` axis.
* Images are RGB ``uint8`` arrays of shape ``H x W x 3``; depth is ``float32`` metres ``H x W``.

Motion methods block until the motion has finished, was stopped, or was refused (velocity
commands for servoing are the exception: they return at once). A backend runs
at most one motion at a time: a second motion request while one runs raises :class:`RobotBusy`
instead of blending the two. :meth:`Robot.stop` may be called from any thread at any time and is
never blocked by a running motion.

Besides the abstract methods every backend implements, :class:`Robot` declares a few *extras*
with a default for a backend that lacks them (its configuration, whether it is connected or
moving, whether its clock is real time, its camera renderer, the path of its last motion), and
:class:`Kinematic` names what a backend that knows its forward kinematics offers. Callers use
these, never ``getattr`` probes; the simulator's editable scene is
:class:`sim_backend.scene.SimulatedScene`.
"""

from __future__ import annotations

import abc
import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

NUM_JOINTS = 7


class RobotError(Exception):
    """Base class of every error a robot backend raises on purpose."""


class MotionRefused(RobotError):
    """The motion was not started because it is invalid (unreachable, outside the workspace, NaN,
    beyond joint limits). The robot has not moved."""


class RobotBusy(RobotError):
    """Another motion is running; the request was not started."""


class UnknownObject(RobotError, KeyError):
    """A scene object name (or library entry) that does not exist."""

    def __str__(self) -> str:  # KeyError quotes its message; we want it plain.
        return str(self.args[0]) if self.args else "unknown object"


@dataclass(frozen=True)
class Pose:
    """A rigid pose: position in metres and unit quaternion ``(x, y, z, w)``."""

    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def as_lists(self) -> tuple[list[float], list[float]]:
        return list(self.position), list(self.orientation)


@dataclass(frozen=True)
class RobotState:
    """A consistent snapshot of the robot, all taken at the same simulation instant."""

    joint_positions: tuple[float, ...]
    """The 7 arm joint angles, radians."""
    gripper_width: float
    """Distance between the fingers, metres (0 closed, about 0.08 fully open)."""
    ee_pose: Pose
    """End-effector (grasp point) pose in the base frame."""
    holding_object: str | None
    """Name of the scene object both fingers are touching, or ``None``."""
    moving: bool
    """Whether a motion is currently executing."""
    time: float
    """Backend clock in seconds (simulated time for a simulator)."""


@dataclass(frozen=True)
class CameraFrame:
    """One wrist-camera frame."""

    rgb: np.ndarray
    """``H x W x 3`` uint8 RGB."""
    depth: np.ndarray | None
    """``H x W`` float32 distance along the optical axis, metres (``None`` if not asked for)."""
    time: float
    """Backend clock at which the scene was captured."""
    ee_pose: Pose
    """End-effector pose when the frame was captured."""


class MotionStatus(str, enum.Enum):
    COMPLETED = "completed"
    STOPPED = "stopped"
    """Interrupted by :meth:`Robot.stop`; the robot holds where it was when stopped."""
    TIMEOUT = "timeout"
    """The controller did not settle on the target in the allowed time."""


@dataclass(frozen=True)
class MotionResult:
    status: MotionStatus
    duration: float
    """Backend time the motion took, seconds."""
    details: dict = field(default_factory=dict)

    @property
    def completed(self) -> bool:
        return self.status is MotionStatus.COMPLETED


@dataclass(frozen=True)
class GripperResult(MotionResult):
    width: float = 0.0
    holding_object: str | None = None


TOOLS = ("parallel_gripper",)
"""The tools a robot may carry on its flange (:attr:`Robot.tool`)."""


class Robot(abc.ABC):
    """A collaborative arm with a parallel gripper and a wrist camera.

    Implementations must be thread-safe: any method may be called from any thread.
    """

    # -- lifecycle -------------------------------------------------------------------------
    @abc.abstractmethod
    def connect(self) -> None:
        """Acquire the hardware (or start the simulator). Idempotent."""

    @abc.abstractmethod
    def disconnect(self) -> None:
        """Stop motion and release the hardware. Idempotent."""

    # -- state -----------------------------------------------------------------------------
    @abc.abstractmethod
    def get_state(self) -> RobotState:
        """The current state, taken at one instant."""

    # -- motion ----------------------------------------------------------------------------
    @abc.abstractmethod
    def move_to_joints(self, joint_positions: Sequence[float], speed: float = 1.0) -> MotionResult:
        """Move to 7 joint angles (radians), interpolating in joint space.

        ``speed`` in (0, 1] scales time: velocity limits by ``speed``, accelerations by its square. Raises
        :class:`MotionRefused` for targets beyond the joint limits or whose end-effector pose
        leaves the workspace, :class:`RobotBusy` while another motion runs.
        """

    @abc.abstractmethod
    def move_to_pose(self, pose: Pose, speed: float = 1.0) -> MotionResult:
        """Move the end effector to ``pose`` (base frame) along a straight line, slerping the
        orientation. The whole line is checked before the robot moves: if any part of it is
        unreachable or outside the workspace, :class:`MotionRefused` is raised and nothing moves.
        """

    @abc.abstractmethod
    def set_ee_velocity(
        self,
        linear: Sequence[float],
        angular_z: float = 0.0,
        frame: str = "base",
        duration: float = 0.2,
    ) -> None:
        """Drive the end effector at a twist, for servoing. Returns at once.

        ``linear`` is ``(vx, vy, vz)`` in m/s and ``angular_z`` the rate in rad/s about the
        ``z`` axis of ``frame``: ``"base"`` (the vertical axis, linear velocity in the base frame)
        or ``"tool"`` (the approach axis, linear velocity in the EE frame). The other two rotation
        rates are held at zero. The twist is a watchdog command: it lasts ``duration`` seconds
        unless renewed by another call, then the arm decelerates and holds. Motion that would leave
        the workspace or the joint limits stops at the boundary.
        """

    @abc.abstractmethod
    def wait(self, seconds: float) -> None:
        """Block until ``seconds`` of backend time have passed (simulated time in a simulator)."""

    @abc.abstractmethod
    def wait_until_idle(self, timeout: float = 30.0) -> bool:
        """Block until no motion runs (or ``timeout`` wall seconds pass); true if idle."""

    @abc.abstractmethod
    def stop(self) -> None:
        """Halt any motion at once and hold the current position. Never blocks on a motion."""

    # -- gripper ---------------------------------------------------------------------------
    @abc.abstractmethod
    def open_gripper(self, width: float | None = None) -> GripperResult:
        """Open the fingers to ``width`` metres (fully open when ``None``)."""

    @abc.abstractmethod
    def close_gripper(self) -> GripperResult:
        """Close the fingers with the grasp force until they stop; report what is held."""

    # -- sensing ---------------------------------------------------------------------------
    @abc.abstractmethod
    def capture_frame(self, include_depth: bool = True) -> CameraFrame:
        """Render or grab one wrist-camera frame (RGB, and depth unless not wanted)."""

    # -- extras (defaults for a backend without them) ---------------------------------------
    config: Any = None
    """The backend's own configuration (e.g. :class:`~sim_backend.sim_panda.SimPandaConfig`),
    ``None`` if it has none to show."""

    @property
    def connected(self) -> bool:
        """Whether the backend is connected (:meth:`connect` called, :meth:`disconnect` not since).
        Default: true (a backend that cannot tell is assumed to be)."""
        return True

    @property
    def is_moving(self) -> bool:
        """Whether a motion runs now, without taking a whole :meth:`get_state` snapshot where the
        backend can tell more cheaply. Default: ``get_state().moving``."""
        return self.get_state().moving

    @property
    def realtime(self) -> bool | None:
        """Whether the backend's clock runs at wall-clock rate (a simulator may run faster);
        ``None`` (the default) if the backend does not say."""
        return None

    @property
    def renderer_name(self) -> str | None:
        """The camera renderer in use (``None`` until it runs, or if the backend has none to name)."""
        return None

    def start_renderer(self) -> None:
        """Start the wrist camera's renderer now rather than at the first frame (it may take
        seconds). Default: nothing to start."""
        return None

    def last_motion_path(self) -> list[tuple[float, tuple[float, float, float]]]:
        """``(time, ee_position)`` samples of the latest (or running) motion, oldest first.
        Default, for a backend that does not record it: one sample, where the end effector is now."""
        state = self.get_state()
        return [(state.time, state.ee_pose.position)]

    @property
    def capabilities(self) -> frozenset[str]:
        """What this robot can sense, by name: ``"wrist_camera"`` (colour frames from
        :meth:`capture_frame`) and ``"wrist_depth"`` (depth with them). Controllers declare what
        they need, and a replay is refused before it starts when the robot lacks it. A backend
        without a camera, or without depth, overrides this."""
        return frozenset({"wrist_camera", "wrist_depth"})

    @property
    def tool(self) -> str:
        """The tool on the flange, one of :data:`TOOLS`."""
        return "parallel_gripper"

    @property
    def camera_model(self) -> Any:
        """The wrist camera's optics and mount (a :class:`sim_backend.camera.WristCameraSpec`:
        image size, field of view, offset from the grasp point in the EE frame), for what needs
        to know where a pixel looks (the depth check before an approach, a scripting user);
        ``None`` (the default) if the backend does not know it."""
        return None

    # -- convenience -----------------------------------------------------------------------
    def __enter__(self) -> Robot:
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.disconnect()


@runtime_checkable
class Kinematic(Protocol):
    """A backend that computes its own forward kinematics (the simulated Panda does)."""

    def forward_kinematics(self, joint_positions: Sequence[float]) -> Pose:
        """The end-effector pose (base frame) at these 7 joint angles; nothing moves."""
        ...


def validate_finite(values: Sequence[float], what: str, length: int | None = None) -> list[float]:
    """Return ``values`` as floats, raising :class:`MotionRefused` for a wrong length or a NaN/inf."""
    out = [float(v) for v in values]
    if length is not None and len(out) != length:
        raise MotionRefused(f"{what} needs {length} values, got {len(out)}")
    if not all(math.isfinite(v) for v in out):
        raise MotionRefused(f"{what} contains NaN or infinity: {out}")
    return out


MIN_SPEED = 0.001
"""Slowest speed a motion may be asked for, as a fraction of the arm's: below it a 1 cm jog takes
more than a minute (and near zero a motion never ends, or divides by zero)."""


def validate_speed(speed: float) -> float:
    """``speed`` checked: finite, in [:data:`MIN_SPEED`, 1]; else :class:`MotionRefused`."""
    (speed,) = validate_finite([speed], "speed")
    if not MIN_SPEED <= speed <= 1.0:
        raise MotionRefused(f"speed must be in [{MIN_SPEED:g}, 1] (a fraction of the arm's), got {speed:g}")
    return speed


MAX_TWIST_DURATION = 2.0
"""Longest a twist command (:meth:`Robot.set_ee_velocity`) may last unless renewed, seconds."""


def validate_twist(linear: Sequence[float], angular_z: float, frame: str,
                   duration: float) -> tuple[np.ndarray, float, float]:
    """The arguments of :meth:`Robot.set_ee_velocity` checked (finite, a known frame, a duration
    in (0, :data:`MAX_TWIST_DURATION`]): ``(linear, angular_z, duration)``; else
    :class:`MotionRefused` saying what to fix."""
    linear_v = np.array(validate_finite(linear, "linear velocity", 3))
    (angular_z,) = validate_finite([angular_z], "angular velocity")
    (duration,) = validate_finite([duration], "duration")
    if frame not in ("base", "tool"):
        raise MotionRefused(f"frame must be 'base' or 'tool', got {frame!r}")
    if not 0 < duration <= MAX_TWIST_DURATION:
        raise MotionRefused(f"duration must be in (0, {MAX_TWIST_DURATION:g}] seconds, got {duration}")
    return linear_v, angular_z, duration


def scaled_to_unit_length(values: Sequence[float]) -> tuple[tuple[float, ...], float]:
    """``values`` (finite) divided by their length, and the length (``inf`` beyond the largest
    float); exact for huge and tiny components alike, where squaring them would overflow or
    underflow. All zeros: zeros and 0."""
    scale = max((abs(v) for v in values), default=0.0)
    if scale == 0.0:
        return tuple(0.0 for _ in values), 0.0
    scaled = [v / scale for v in values]
    length = math.hypot(*scaled)
    return tuple(v / length for v in scaled), scale * length


def normalize_quaternion(q: Sequence[float]) -> tuple[float, float, float, float]:
    """Unit quaternion from ``q`` (x, y, z, w); refuses a zero or non-finite quaternion."""
    unit, norm = scaled_to_unit_length(validate_finite(q, "orientation quaternion", 4))
    if norm < 1e-6:
        raise MotionRefused("orientation quaternion has zero length")
    return unit  # type: ignore[return-value]
