"""The robot service: owns the robot for the server, runs motions one at a time in a worker
thread, and turns API requests (jogs, moves, gripper) into calls of the ``Robot`` interface.

A motion request either waits for the motion to finish, or (``wait=False``) returns as soon as
the motion runs. Either way a request that arrives while a motion is planned or running is
refused with :class:`RobotBusy`; nothing is ever queued behind a running motion.
"""

from __future__ import annotations

import itertools
import logging
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from server.core.config import Settings
from server.geometry import quaternion_about_z, quaternion_multiply, rotation_matrix
from server.services.camera import CameraStream
from sim_backend.camera import WristCameraSpec
from sim_backend.kinematics import PandaKinematics, Workspace
from sim_backend.robot import (
    GripperResult,
    Kinematic,
    MotionRefused,
    MotionResult,
    Pose,
    Robot,
    RobotBusy,
    RobotState,
)
from sim_backend.safety import EStopEngaged, SafeRobot, SafetyLimits
from sim_backend.scene import PRESETS
from sim_backend.sim_panda import SimPanda, SimPandaConfig

log = logging.getLogger(__name__)


# How long a non-blocking request waits for the motion to be planned and started.
START_TIMEOUT = 10.0
# How long stop() waits for the interrupted request to wind down.
STOP_GRACE = 3.0
# Joints that moved more than this while a still snapshot was taken mean the robot was not still.
STILL_TOLERANCE = 1e-3  # radians


def build_sim_robot(settings: Settings) -> Robot:
    """A (not yet connected) simulated Panda configured from ``settings``."""
    if settings.scene_preset not in PRESETS:
        raise ValueError(f"unknown scene preset {settings.scene_preset!r}: use one of {', '.join(PRESETS)}")
    return SimPanda(SimPandaConfig(
        realtime=settings.realtime,
        renderer=settings.renderer,
        scene_preset=settings.scene_preset,
        camera=WristCameraSpec(width=settings.camera_width, height=settings.camera_height),
        workspace=settings.workspace,
    ))


@dataclass
class MotionRecord:
    """One motion accepted by the service, running or finished."""

    motion_id: int
    kind: str
    future: Future = field(repr=False)

    @property
    def done(self) -> bool:
        return self.future.done()

    @property
    def result(self) -> MotionResult | None:
        if not self.future.done() or self.future.exception() is not None:
            return None
        return self.future.result()

    @property
    def error(self) -> BaseException | None:
        return self.future.exception() if self.future.done() else None

    @property
    def status(self) -> str:
        if not self.future.done():
            return "running"
        error = self.future.exception()
        if isinstance(error, (MotionRefused, RobotBusy)):
            return "refused"
        if error is not None:
            return "failed"
        return self.future.result().status.value


class RobotService:
    """``robot``, wrapped in :class:`SafeRobot` with ``limits``: every motion, from whichever part
    of the server, goes through :attr:`robot` and its checks."""

    def __init__(self, robot: Robot, camera_fps: float, limits: SafetyLimits | None = None) -> None:
        if not isinstance(robot, SafeRobot):
            forward = (robot.forward_kinematics if isinstance(robot, Kinematic)
                       else lambda q: self._solver().forward(q))  # its own physics client, on first use
            robot = SafeRobot(robot, limits, forward)
        self.robot: SafeRobot = robot
        self.camera = CameraStream(robot, camera_fps)
        self._executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="cobot-motion")
        self._lock = threading.Lock()
        self._ids = itertools.count(1)
        self._current: MotionRecord | None = None
        self._kinematics: PandaKinematics | None = None
        self._kinematics_lock = threading.Lock()
        self._halt_listeners: list[Callable[[], None]] = []

    def close(self) -> None:
        """Stop any motion and the camera stream (the robot itself stays connected)."""
        self.camera.close()
        self.stop()
        self._executor.shutdown(wait=True, cancel_futures=True)
        with self._kinematics_lock:
            if self._kinematics is not None:
                self._kinematics.close()
                self._kinematics = None

    # -- state -----------------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self.robot.connected

    @property
    def renderer_name(self) -> str | None:
        return self.robot.renderer_name

    def state(self) -> RobotState:
        return self.robot.get_state()

    @property
    def last_motion(self) -> MotionRecord | None:
        return self._current

    def _robot_is_moving(self) -> bool:
        return self.robot.is_moving

    def _check_idle_locked(self) -> MotionRecord | None:
        current = self._current
        if current is not None and not current.done:
            raise RobotBusy(f"the robot is busy with motion {current.motion_id} ({current.kind}); "
                            "stop it or wait for it to finish")
        if self._robot_is_moving():
            raise RobotBusy("the robot is busy with a motion")
        return current

    def capture_still(self) -> tuple[RobotState, np.ndarray]:
        """The robot's state and a wrist-camera image captured after this call, taken while the
        robot stands still. Raises :class:`RobotBusy` if a motion runs, or one starts before the
        capture is done, so that a recorded step never pairs one instant's pose with another's
        image."""
        with self._lock:
            before = self._check_idle_locked()
        state = self.state()
        rgb = self.camera.frame().rgb
        after = self.state()
        moved = float(np.max(np.abs(np.subtract(after.joint_positions, state.joint_positions))))
        if self._current is not before or state.moving or after.moving or moved > STILL_TOLERANCE:
            raise RobotBusy("the robot moved while its state and camera frame were captured; "
                            "capture again when it stands still")
        return state, rgb

    # -- kinematics ------------------------------------------------------------------------
    @property
    def limits(self) -> SafetyLimits:
        return self.robot.limits

    @property
    def workspace(self) -> Workspace:
        """The box the end effector must stay in."""
        return self.robot.limits.workspace

    def _solver(self) -> PandaKinematics:
        with self._kinematics_lock:
            if self._kinematics is None:  # its own physics client: loaded on first use only
                self._kinematics = PandaKinematics()
            return self._kinematics

    def forward_kinematics(self, joint_positions: Sequence[float]) -> Pose:
        return self.robot.forward_kinematics(joint_positions)

    def inverse_kinematics(self, pose: Pose, seed: Sequence[float]) -> np.ndarray:
        """Joint angles within the limits that put the end effector at ``pose``, near ``seed``;
        :class:`MotionRefused` if there are none. Nothing moves."""
        return self._solver().inverse(pose, seed)

    # -- running motions -------------------------------------------------------------------
    def run_motion(self, kind: str, motion: Callable[[], MotionResult], wait: bool = True) -> MotionRecord:
        """Run ``motion`` in the worker thread. With ``wait`` return when it has finished;
        without, as soon as the robot moves (or the motion has already finished). Errors that
        refuse the motion (bad target, busy) are raised here in both cases."""
        with self._lock:
            if self.robot.estop_engaged:
                raise EStopEngaged()
            self._check_idle_locked()
            record = MotionRecord(next(self._ids), kind, self._executor.submit(motion))
            self._current = record
        log.info("motion %d (%s) accepted", record.motion_id, kind)
        if wait:
            record.future.result()
            return record
        deadline = time.monotonic() + START_TIMEOUT
        while not record.done and not self._robot_is_moving() and time.monotonic() < deadline:
            time.sleep(0.002)
        if record.done:
            record.future.result()  # re-raise a refusal
        return record

    def stop(self) -> MotionRecord | None:
        """Halt the robot now. Returns the motion that was interrupted, if any, once its
        request has wound down (a motion still being planned ends without starting)."""
        record = self._current
        running = record if record is not None and not record.done else None
        for listener in list(self._halt_listeners):
            listener()
        self.robot.stop()
        if running is not None:
            try:
                running.future.result(timeout=STOP_GRACE)
            except Exception:  # noqa: BLE001 - the outcome is reported by the record
                pass
            log.info("motion %d (%s) stopped", running.motion_id, running.kind)
        return running

    def on_halt(self, listener: Callable[[], None]) -> None:
        """Call ``listener`` (quickly, from any thread) whenever the robot is stopped or
        e-stopped: a closed-loop controller, which commands the arm again and again, must end
        its loop rather than move on after the stop."""
        self._halt_listeners.append(listener)

    @property
    def estop_engaged(self) -> bool:
        return self.robot.estop_engaged

    def estop(self) -> MotionRecord | None:
        """Emergency stop: halt at once from any state, and refuse every motion until cleared
        (the latch is the robot layer's, so a controller commanding the arm directly is refused
        too). Takes no lock a running motion or a waiting request could hold."""
        record = self._current
        running = record if record is not None and not record.done else None
        for listener in list(self._halt_listeners):  # closed loops end before the latch refuses them
            listener()
        self.robot.estop()
        log.warning("emergency stop engaged")
        self.stop()
        return running

    def clear_estop(self) -> None:
        self.robot.clear_estop()
        log.warning("emergency stop cleared")

    # -- motions ---------------------------------------------------------------------------
    def jog(self, translation: Sequence[float], dyaw: float, frame: str, speed: float,
            wait: bool = True) -> MotionRecord:
        """Move the end effector by ``translation`` (metres) and rotate it by ``dyaw`` (radians)
        from where it is now. In the ``base`` frame the translation is along base axes and the
        rotation about the vertical; in the ``tool`` frame both are in the end-effector frame
        (rotation about the approach axis)."""
        if frame not in ("base", "tool"):
            raise MotionRefused(f"frame must be 'base' or 'tool', got {frame!r}")

        def motion() -> MotionResult:
            pose = self.robot.get_state().ee_pose
            rotation = rotation_matrix(pose.orientation)
            delta = np.asarray(translation, float)
            if frame == "tool":
                delta = rotation @ delta
                orientation = quaternion_multiply(pose.orientation, quaternion_about_z(dyaw))
            else:
                orientation = quaternion_multiply(quaternion_about_z(dyaw), pose.orientation)
            target = Pose(tuple(float(v) for v in np.asarray(pose.position) + delta), orientation)
            return self.robot.move_to_pose(target, speed)

        return self.run_motion("jog", motion, wait)

    def move_joints(self, positions: Sequence[float], speed: float, wait: bool = True) -> MotionRecord:
        return self.run_motion("joints", lambda: self.robot.move_to_joints(positions, speed), wait)

    def move_pose(self, position: Sequence[float], orientation: Sequence[float] | None, speed: float,
                  wait: bool = True) -> MotionRecord:
        def motion() -> MotionResult:
            target = orientation if orientation is not None else self.robot.get_state().ee_pose.orientation
            return self.robot.move_to_pose(Pose(tuple(position), tuple(target)), speed)

        return self.run_motion("pose", motion, wait)

    def home(self, speed: float, wait: bool = True) -> MotionRecord:
        return self.run_motion("home", lambda: self.robot.home(speed), wait)

    def gripper(self, action: str, width: float | None = None, wait: bool = True) -> MotionRecord:
        if action == "open":
            def open_gripper() -> GripperResult:
                return self.robot.open_gripper(width)

            run: Callable[[], GripperResult] = open_gripper
        elif action == "close":
            if width is not None:
                raise MotionRefused("width is only used when opening the gripper")
            run = self.robot.close_gripper
        else:
            raise MotionRefused(f"gripper action must be 'open' or 'close', got {action!r}")
        return self.run_motion(f"gripper {action}", run, wait)
