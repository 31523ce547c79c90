"""A simulated Franka Panda workcell on pybullet.

One thread, the *physics thread*, owns the pybullet client: it steps the simulation at 240 Hz
(in real time, or as fast as it can in benchmark mode) and executes the active motion one
control tick per physics step. Every public method may be called from any thread: queries and
scene edits are marshalled into the physics thread between two steps; motions are planned in the
calling thread (IK runs on a separate kinematics-only client) and then handed over. Frames are
rendered in a child process (:mod:`sim_backend.camera`), so a camera stream never stalls the
physics.

Usage::

    with SimPanda(SimPandaConfig(realtime=False)) as robot:
        robot.reset_scene("single")
        obj = robot.get_object("lego")
        robot.move_to_pose(Pose((0.5, 0.0, 0.3), DOWN))
        frame = robot.capture_frame()
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import TypeVar

import numpy as np
import pybullet as p
import pybullet_data

from sim_backend.camera import RenderProcess, WristCameraSpec
from sim_backend.kinematics import (
    ARM_JOINTS,
    EE_LINK,
    FINGER_JOINTS,
    FINGER_MAX,
    JOINT_ACCELERATION,
    JOINT_LOWER,
    JOINT_TORQUE,
    JOINT_UPPER,
    JOINT_VELOCITY,
    PANDA_URDF,
    READY_POSE,
    PandaKinematics,
    Workspace,
    within_joint_limits,
)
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
    normalize_quaternion,
    validate_finite,
    validate_speed,
    validate_twist,
)
from sim_backend.scene import Fixture, ObjectInfo, Scene
from sim_backend.trajectories import JointTrajectory, joint_trajectory, quaternion_angle, slerp

log = logging.getLogger(__name__)
T = TypeVar("T")

# A top-down orientation of the gripper (EE z pointing down, fingers closing along base y).
TOP_DOWN = tuple(p.getQuaternionFromEuler([math.pi, 0.0, 0.0]))


def top_down_orientation(yaw: float) -> tuple[float, float, float, float]:
    """Gripper pointing straight down, turned by ``yaw`` (counter-clockwise seen from above) from
    the ready pose's orientation, in which the fingers close along the base y axis."""
    return tuple(p.getQuaternionFromEuler([math.pi, 0.0, yaw]))  # type: ignore[return-value]


@dataclass
class SimPandaConfig:
    realtime: bool = True
    """Step at wall-clock rate (for operators); false steps as fast as possible (tests, benches)."""
    lockstep: bool = False
    """With ``realtime`` false: simulated time advances only while a caller waits on the robot
    (``wait``, a move, a gripper action, ``wait_until_idle``). A closed-loop controller's
    rendering and thinking then take no simulated time, so its behaviour and its timing in
    simulated seconds do not depend on how fast this machine is: it runs as on a robot with an
    instant camera and computer (benches, tests). Ignored in real time."""
    time_step: float = 1.0 / 240.0
    solver_iterations: int = 150
    camera: WristCameraSpec = field(default_factory=WristCameraSpec)
    renderer: str = "auto"
    """``auto`` (EGL plugin if it loads, else TinyRenderer), ``egl`` or ``tiny``."""
    workspace: Workspace = field(default_factory=Workspace)
    max_linear_speed: float = 0.3
    """End-effector speed limit of Cartesian moves at speed 1.0, m/s."""
    max_linear_acceleration: float = 1.5
    max_angular_speed: float = 1.5
    max_angular_acceleration: float = 6.0
    acceleration_scale: float = 0.5
    """Fraction of Franka's joint acceleration limits used by joint-space moves."""
    gripper_force: float = 20.0
    """Per-finger grasp force, newtons."""
    gripper_speed: float = 0.1
    """Per-finger speed, m/s."""
    scene_preset: str = "default"
    seed: int | None = None
    gui: bool = False
    settle_timeout: float = 3.0
    """How long a motion may take to settle on its target after its trajectory ends, seconds."""
    joint_tolerance: float = 2e-4
    """A motion has arrived when every joint is this close to its target, radians."""
    cartesian_step: float = 0.005
    """Spacing of IK waypoints along a Cartesian line, metres (and 2 degrees of rotation)."""


# ---------------------------------------------------------------------------------------------
# Motions executed by the physics thread, one tick per physics step
# ---------------------------------------------------------------------------------------------


class _Motion:
    kind = "motion"

    def __init__(self) -> None:
        self.finished = threading.Event()
        self.result: MotionResult | None = None
        self.start_time = 0.0

    def begin(self, sim: SimPanda) -> None:
        self.start_time = sim._sim_time

    def tick(self, sim: SimPanda) -> MotionResult | None:
        """Command the motors for this step; return a result when the motion is over."""
        raise NotImplementedError

    def finish(self, result: MotionResult) -> None:
        self.result = result
        self.finished.set()


class _TrajectoryMotion(_Motion):
    kind = "trajectory"

    def __init__(self, trajectory: JointTrajectory, tolerance: float, settle_timeout: float,
                 details: dict | None = None) -> None:
        super().__init__()
        self.trajectory = trajectory
        self.tolerance = tolerance
        self.settle_timeout = settle_timeout
        self.details = details or {}

    def tick(self, sim: SimPanda) -> MotionResult | None:
        t = sim._sim_time - self.start_time
        q_ref, qd_ref = self.trajectory.sample(t)
        sim._command_arm(q_ref, qd_ref)
        if t < self.trajectory.duration:
            return None
        q, qd = sim._arm_joint_states()
        error = float(np.max(np.abs(q - self.trajectory.goal)))
        if error <= self.tolerance and float(np.max(np.abs(qd))) < 0.02:
            return MotionResult(MotionStatus.COMPLETED, t, {**self.details, "joint_error": error})
        if t > self.trajectory.duration + self.settle_timeout:
            return MotionResult(MotionStatus.TIMEOUT, t, {**self.details, "joint_error": error})
        return None


class _VelocityMotion(_Motion):
    """Resolved-rate control of the grasp point toward a reference pose integrated from the
    commanded twist (damped least squares on the Jacobian)."""

    kind = "velocity"

    def __init__(self, sim: SimPanda) -> None:
        super().__init__()
        self.target_twist = np.zeros(6)
        self.twist = np.zeros(6)
        self.expires_at = 0.0
        self.clamped = False
        state = sim._ee_link_state()
        self.ref_pos = np.array(state[0])
        self.ref_quat = np.array(state[1])
        self.q_cmd, _ = sim._arm_joint_states()

    def update(self, twist: np.ndarray, expires_at: float) -> None:
        self.target_twist = twist
        self.expires_at = expires_at

    def tick(self, sim: SimPanda) -> MotionResult | None:
        cfg = sim.config
        dt = cfg.time_step
        if sim._sim_time >= self.expires_at:
            self.target_twist = np.zeros(6)
        # Acceleration-limited approach to the commanded twist.
        max_dv = np.array([cfg.max_linear_acceleration] * 3 + [cfg.max_angular_acceleration] * 3) * dt
        self.twist = self.twist + np.clip(self.target_twist - self.twist, -max_dv, max_dv)
        lin, ang = self.twist[:3], self.twist[3:]
        new_pos = self.ref_pos + lin * dt
        clamped = sim.config.workspace.clamp(new_pos)
        if not np.allclose(clamped, new_pos):
            self.clamped = True
            self.twist[:3] = 0.0
        self.ref_pos = clamped
        angle = float(np.linalg.norm(ang)) * dt
        if angle > 0:
            axis = ang / np.linalg.norm(ang)
            dq = p.getQuaternionFromAxisAngle(axis.tolist(), angle)
            _, rot = p.multiplyTransforms([0, 0, 0], dq, [0, 0, 0], self.ref_quat.tolist())
            self.ref_quat = np.array(rot)
        pos, quat = sim._ee_link_state()
        err_pos = self.ref_pos - np.array(pos)
        err_rot = _rotation_error(np.array(quat), self.ref_quat)
        xdot = np.concatenate([lin + 20.0 * err_pos, ang + 20.0 * err_rot])
        q, _ = sim._arm_joint_states()
        jac = sim._jacobian(q)
        damping = 1e-4
        qd = jac.T @ np.linalg.solve(jac @ jac.T + damping * np.eye(6), xdot)
        qd = np.clip(qd, -JOINT_VELOCITY, JOINT_VELOCITY)
        q_next = self.q_cmd + qd * dt
        limited = np.clip(q_next, JOINT_LOWER + 0.01, JOINT_UPPER - 0.01)
        if not np.allclose(limited, q_next):
            self.clamped = True
            qd = np.where(limited != q_next, 0.0, qd)
        self.q_cmd = limited
        sim._command_arm(self.q_cmd, qd)
        idle = not self.target_twist.any() and not self.twist.any()
        if idle and np.linalg.norm(err_pos) < 2e-4:
            return MotionResult(MotionStatus.COMPLETED, sim._sim_time - self.start_time,
                                {"clamped": self.clamped})
        return None


class _GripperMotion(_Motion):
    kind = "gripper"

    def __init__(self, width: float, force: float, speed: float, timeout: float = 3.0) -> None:
        super().__init__()
        self.width = width
        self.force = force
        self.speed = speed
        self.timeout = timeout
        self.still_steps = 0

    def begin(self, sim: SimPanda) -> None:
        super().begin(sim)
        positions, _ = sim._finger_states()
        self.from_position = float(np.mean(positions))

    def tick(self, sim: SimPanda) -> MotionResult | None:
        t = sim._sim_time - self.start_time
        # Each finger's target moves at the gripper speed toward half the target width.
        goal = self.width / 2
        step = self.speed * t
        target = (max(goal, self.from_position - step) if goal < self.from_position
                  else min(goal, self.from_position + step))
        sim._command_fingers(target, self.force)
        positions, velocities = sim._finger_states()
        width = float(sum(positions))
        reached = abs(width - self.width) < 0.001
        still = max(abs(v) for v in velocities) < 0.002
        self.still_steps = self.still_steps + 1 if still else 0
        if target == goal and (reached or self.still_steps > 24):
            return GripperResult(MotionStatus.COMPLETED, t, {}, width=width,
                                 holding_object=sim._held_object())
        if t > self.timeout:
            return GripperResult(MotionStatus.TIMEOUT, t, {}, width=width,
                                 holding_object=sim._held_object())
        return None


def _rotation_error(current: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Axis-angle vector (base frame) rotating ``current`` onto ``target``."""
    inv = p.invertTransform([0, 0, 0], current.tolist())[1]
    _, diff = p.multiplyTransforms([0, 0, 0], target.tolist(), [0, 0, 0], inv)
    diff = np.array(diff)
    if diff[3] < 0:
        diff = -diff
    s = np.linalg.norm(diff[:3])
    if s < 1e-12:
        return np.zeros(3)
    angle = 2 * math.atan2(s, diff[3])
    return diff[:3] / s * angle


# ---------------------------------------------------------------------------------------------
# The robot
# ---------------------------------------------------------------------------------------------


class SimPanda(Robot):
    """Franka Panda with gripper and wrist camera in a pybullet workcell (table, bin, objects)."""

    def __init__(self, config: SimPandaConfig | None = None) -> None:
        self.config = config or SimPandaConfig()
        self._commands: queue.SimpleQueue = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._running = threading.Event()
        self._stop_requested = threading.Event()
        self._stop_generation = 0
        """Counts stop() calls: a motion planned before a stop must not start after it."""
        self._halted = threading.Event()
        self._motion: _Motion | None = None
        self._path: list[tuple[float, tuple[float, float, float]]] = []
        self._path_motion: _Motion | None = None
        self._waiters: list[tuple[float, threading.Event]] = []
        self._sim_time = 0.0
        self._steps = 0
        self._wall_start = 0.0
        self._lag_resets = 0
        self._lockstep = self.config.lockstep and not self.config.realtime
        self._idle_waiters = 0  # callers in wait_until_idle (lockstep: time flows for them)
        self._idle_lock = threading.Lock()
        self._client: int | None = None
        self._kin: PandaKinematics | None = None
        self._renderer: RenderProcess | None = None
        self._connect_lock = threading.Lock()

    # -- lifecycle -------------------------------------------------------------------------
    def connect(self) -> None:
        with self._connect_lock:
            if self._running.is_set():
                return
            cfg = self.config
            self._client = p.connect(p.GUI if cfg.gui else p.DIRECT)
            try:
                self._build_world(self._client)
                self._kin = PandaKinematics()
            except BaseException:
                p.disconnect(self._client)
                self._client = None
                raise
            self._renderer = RenderProcess(_data_file(PANDA_URDF), cfg.renderer)
            self._wall_start = time.perf_counter()
            self._running.set()
            self._thread = threading.Thread(target=self._physics_loop, name="cobot-physics", daemon=True)
            self._thread.start()
        # Let objects settle on the table before anyone looks.
        self.wait(0.25)

    def _build_world(self, c: int) -> None:
        cfg = self.config
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        p.setTimeStep(cfg.time_step, physicsClientId=c)
        p.setPhysicsEngineParameter(numSolverIterations=cfg.solver_iterations, physicsClientId=c)
        # Inertia from the collision shapes: the URDF's own inertia tensors make the wrist
        # joints ring for a second after an abrupt stop.
        self.robot_body = p.loadURDF(PANDA_URDF, useFixedBase=True, physicsClientId=c)
        for j, v in zip(ARM_JOINTS, READY_POSE, strict=True):
            p.resetJointState(self.robot_body, j, float(v), physicsClientId=c)
        # Bullet keeps one velocity cap per multibody, not per joint: set it to the fastest
        # joint's limit; trajectories respect each joint's own limit.
        p.changeDynamics(self.robot_body, 0, maxJointVelocity=float(JOINT_VELOCITY.max()),
                         physicsClientId=c)
        for j in FINGER_JOINTS:
            p.resetJointState(self.robot_body, j, FINGER_MAX, physicsClientId=c)
            p.changeDynamics(self.robot_body, j, lateralFriction=1.5, spinningFriction=0.003,
                             frictionAnchor=True, physicsClientId=c)
        self.scene = Scene(c, np.random.default_rng(cfg.seed))
        self.scene.build_static()
        if cfg.scene_preset:
            self.scene.reset(cfg.scene_preset)
        self._command_arm(READY_POSE, np.zeros(7))
        self._command_fingers(FINGER_MAX, cfg.gripper_force)

    def disconnect(self) -> None:
        with self._connect_lock:
            if not self._running.is_set():
                return
            self.stop()
            self._running.clear()
            if self._thread is not None:
                self._thread.join(timeout=5)
            self._fail_pending(RobotError("the robot was disconnected"))
            if self._renderer is not None:
                self._renderer.close()
            if self._kin is not None:
                self._kin.close()
            p.disconnect(self._client)
            self._client = None

    @property
    def connected(self) -> bool:
        return self._running.is_set()

    # -- physics thread --------------------------------------------------------------------
    def _physics_loop(self) -> None:
        dt = self.config.time_step
        next_wall = time.perf_counter()
        while self._running.is_set():
            self._drain_commands()
            if self._lockstep and not self._time_wanted():
                time.sleep(0.0002)
                continue
            if not self.config.realtime and self._steps % 4 == 0:
                # Running flat out, this loop takes the GIL straight back after each release:
                # other threads (callers queueing a command, or reading their answer) would wait
                # up to a second. A sleep every few steps lets them in.
                time.sleep(0)
            if self._stop_requested.is_set():
                self._halt()
                self._stop_requested.clear()
                self._halted.set()
            motion = self._motion
            if motion is not None:
                self._trace(motion)
                try:
                    result = motion.tick(self)
                except Exception as exc:  # noqa: BLE001 - a bug must not kill the physics thread
                    log.exception("motion failed")
                    self._hold_current()
                    result = MotionResult(MotionStatus.STOPPED, 0.0, {"error": repr(exc)})
                if result is not None:
                    self._motion = None
                    motion.finish(result)
            p.stepSimulation(physicsClientId=self._client)
            self._steps += 1
            self._sim_time = self._steps * dt
            if self._waiters:
                self._wake_waiters()
            if self.config.realtime:
                next_wall += dt
                delay = next_wall - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                elif delay < -0.25:  # far behind (e.g. the process was suspended): don't sprint
                    next_wall = time.perf_counter()
                    self._lag_resets += 1

    def _time_wanted(self) -> bool:
        """Lockstep: whether anyone waits for simulated time to pass (physics thread)."""
        motion = self._motion
        return bool(self._waiters or self._idle_waiters or self._stop_requested.is_set()
                    or (motion is not None and not isinstance(motion, _VelocityMotion)))

    def _trace(self, motion: _Motion) -> None:
        """Record the end-effector path of the current motion (every other step)."""
        if motion is not self._path_motion:
            self._path_motion, self._path = motion, []
        if self._steps % 2 == 0:
            self._path.append((self._sim_time, self._ee_link_state()[0]))

    def _drain_commands(self) -> int:
        """Run the queued commands; returns how many were run."""
        served = 0
        while True:
            try:
                fn, future = self._commands.get_nowait()
            except queue.Empty:
                return served
            served += 1
            if not future.set_running_or_notify_cancel():
                continue
            try:
                future.set_result(fn())
            except BaseException as exc:  # noqa: BLE001 - handed back to the caller
                future.set_exception(exc)

    def _wake_waiters(self) -> None:
        now = self._sim_time
        remaining = []
        for deadline, event in self._waiters:
            if now >= deadline:
                event.set()
            else:
                remaining.append((deadline, event))
        self._waiters = remaining

    def _fail_pending(self, exc: Exception) -> None:
        self._drain_commands_with(exc)
        if self._motion is not None:
            self._motion.finish(MotionResult(MotionStatus.STOPPED, 0.0, {"error": str(exc)}))
            self._motion = None
        for _, event in self._waiters:
            event.set()
        self._waiters = []

    def _drain_commands_with(self, exc: Exception) -> None:
        while True:
            try:
                _, future = self._commands.get_nowait()
            except queue.Empty:
                return
            if future.set_running_or_notify_cancel():
                future.set_exception(exc)

    def _call(self, fn: Callable[[], T], timeout: float = 30.0) -> T:
        """Run ``fn`` in the physics thread between two steps and return its result."""
        if not self._running.is_set():
            raise RobotError("the robot is not connected")
        if threading.current_thread() is self._thread:
            return fn()
        future: Future = Future()
        self._commands.put((fn, future))
        return future.result(timeout=timeout)

    # -- low level (physics thread only) ---------------------------------------------------
    def _arm_joint_states(self) -> tuple[np.ndarray, np.ndarray]:
        states = p.getJointStates(self.robot_body, ARM_JOINTS, physicsClientId=self._client)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def _finger_states(self) -> tuple[list[float], list[float]]:
        states = p.getJointStates(self.robot_body, FINGER_JOINTS, physicsClientId=self._client)
        return [s[0] for s in states], [s[1] for s in states]

    def _ee_link_state(self):
        s = p.getLinkState(self.robot_body, EE_LINK, computeForwardKinematics=True,
                           physicsClientId=self._client)
        return s[4], s[5]

    def _jacobian(self, q: np.ndarray) -> np.ndarray:
        fingers, _ = self._finger_states()
        joints = list(map(float, q)) + fingers
        zeros = [0.0] * 9
        lin, ang = p.calculateJacobian(self.robot_body, EE_LINK, [0, 0, 0], joints, zeros, zeros,
                                       physicsClientId=self._client)
        return np.vstack([np.array(lin)[:, :7], np.array(ang)[:, :7]])

    def _command_arm(self, q: np.ndarray, qd: np.ndarray) -> None:
        p.setJointMotorControlArray(
            self.robot_body, ARM_JOINTS, p.POSITION_CONTROL,
            targetPositions=[float(v) for v in q], targetVelocities=[float(v) for v in qd],
            forces=JOINT_TORQUE.tolist(), positionGains=[0.3] * 7, velocityGains=[1.0] * 7,
            physicsClientId=self._client,
        )

    def _command_fingers(self, position: float, force: float) -> None:
        p.setJointMotorControlArray(
            self.robot_body, FINGER_JOINTS, p.POSITION_CONTROL,
            targetPositions=[position, position], forces=[force, force],
            positionGains=[0.05, 0.05], physicsClientId=self._client,
        )

    def _hold_current(self) -> None:
        q, _ = self._arm_joint_states()
        self._command_arm(q, np.zeros(7))

    def _halt(self) -> None:
        self._hold_current()
        if self._motion is not None:
            motion, self._motion = self._motion, None
            motion.finish(MotionResult(MotionStatus.STOPPED, self._sim_time - motion.start_time,
                                       {"reason": "stop requested"}))

    def _held_object(self) -> str | None:
        touching = []
        for link in FINGER_JOINTS:
            contacts = p.getContactPoints(bodyA=self.robot_body, linkIndexA=link,
                                          physicsClientId=self._client)
            touching.append({c[2] for c in contacts})
        for body in touching[0] & touching[1]:
            name = self.scene.name_of_body(body)
            if name is not None:
                return name
        return None

    def _snapshot(self) -> RobotState:
        q, _ = self._arm_joint_states()
        fingers, _ = self._finger_states()
        pos, orn = self._ee_link_state()
        return RobotState(
            joint_positions=tuple(float(v) for v in q),
            gripper_width=float(sum(fingers)),
            ee_pose=Pose(tuple(pos), tuple(orn)),
            holding_object=self._held_object(),
            moving=self._motion is not None,
            time=self._sim_time,
        )

    def _start(self, motion: _Motion, stop_generation: int | None = None) -> None:
        """Physics thread: make ``motion`` the active one, or refuse if another runs. A motion
        whose planning began before the latest stop() ends at once as stopped."""
        if self._motion is not None:
            raise RobotBusy(f"the robot is busy with a {self._motion.kind} motion")
        if stop_generation is not None and stop_generation != self._stop_generation:
            motion.finish(MotionResult(MotionStatus.STOPPED, 0.0, {"reason": "stop requested"}))
            return
        motion.begin(self)
        self._motion = motion

    def _run(self, motion: _Motion, stop_generation: int) -> MotionResult:
        """Hand ``motion`` to the physics thread and wait for it to end. ``stop_generation`` is
        the stop counter read before the motion was planned."""
        self._call(lambda: self._start(motion, stop_generation))
        while not motion.finished.wait(0.5):
            if not self._running.is_set():
                raise RobotError("the robot was disconnected during the motion")
        assert motion.result is not None
        return motion.result

    def _ensure_idle(self) -> None:
        motion = self._motion
        if motion is not None:
            raise RobotBusy(f"the robot is busy with a {motion.kind} motion")

    # -- state -----------------------------------------------------------------------------
    def get_state(self) -> RobotState:
        return self._call(self._snapshot)

    @property
    def is_moving(self) -> bool:
        return self._motion is not None

    @property
    def realtime(self) -> bool:
        return self.config.realtime

    @property
    def camera_model(self) -> WristCameraSpec:
        return self.config.camera

    def stats(self) -> dict:
        """Clock figures: simulated time, wall time since connect, physics steps."""
        wall = time.perf_counter() - self._wall_start
        return {"sim_time": self._sim_time, "wall_time": wall, "steps": self._steps,
                "real_time_factor": self._sim_time / wall if wall > 0 else 0.0,
                "lag_resets": self._lag_resets}

    def last_motion_path(self) -> list[tuple[float, tuple[float, float, float]]]:
        """``(time, ee_position)`` samples of the latest (or running) motion, 120 per second."""
        return list(self._path)

    def forward_kinematics(self, joint_positions: Sequence[float]) -> Pose:
        assert self._kin is not None
        return self._kin.forward(validate_finite(joint_positions, "joint positions", 7))

    # -- motion ----------------------------------------------------------------------------
    def move_to_joints(self, joint_positions: Sequence[float], speed: float = 1.0) -> MotionResult:
        stop_generation = self._stop_generation
        q_goal = np.array(validate_finite(joint_positions, "joint positions", 7))
        speed = _check_speed(speed)
        self._check_joint_limits(q_goal)
        self._check_workspace(self.forward_kinematics(q_goal).position, "the target pose")
        self._ensure_idle()
        start = np.array(self.get_state().joint_positions)
        traj = joint_trajectory(np.vstack([start, q_goal]), JOINT_VELOCITY * speed,
                                JOINT_ACCELERATION * self.config.acceleration_scale * speed**2)
        return self._run(_TrajectoryMotion(traj, self.config.joint_tolerance,
                                           self.config.settle_timeout, {"kind": "joint"}),
                         stop_generation)

    def plan_cartesian(self, pose: Pose,
                       start_q: Sequence[float] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """IK waypoints (N x 7) along the straight line from the current pose to ``pose``, and
        the interpolation parameter of each. Refuses if any point is unreachable."""
        assert self._kin is not None
        target_pos = np.array(validate_finite(pose.position, "position", 3))
        target_quat = np.array(normalize_quaternion(pose.orientation))
        self._check_workspace(target_pos, "the target pose")
        q0 = np.array(start_q if start_q is not None else self.get_state().joint_positions)
        start = self._kin.forward(q0)
        p0, r0 = np.array(start.position), np.array(start.orientation)
        distance = float(np.linalg.norm(target_pos - p0))
        angle = quaternion_angle(r0, target_quat)
        n = max(2, int(math.ceil(max(distance / self.config.cartesian_step, angle / math.radians(2)))) + 1)
        u = np.linspace(0.0, 1.0, n)
        waypoints = [q0]
        for k in range(1, n):
            pos = p0 + u[k] * (target_pos - p0)
            quat = slerp(r0, target_quat, u[k])
            try:
                q = self._kin.inverse(Pose(tuple(pos), tuple(quat)), waypoints[-1])
            except MotionRefused as exc:
                where = "the target" if k == n - 1 else f"{100 * u[k]:.0f}% along the line"
                raise MotionRefused(f"straight line blocked at {where}: {exc}") from None
            jump = float(np.max(np.abs(q - waypoints[-1])))
            if jump > 0.35:
                raise MotionRefused(
                    f"straight line passes through a singularity or needs a change of arm "
                    f"configuration at {100 * u[k]:.0f}% (a joint would jump {jump:.2f} rad); "
                    "use a joint move or an intermediate pose"
                )
            waypoints.append(q)
        return np.array(waypoints), u

    def move_to_pose(self, pose: Pose, speed: float = 1.0) -> MotionResult:
        stop_generation = self._stop_generation
        speed = _check_speed(speed)
        self._ensure_idle()
        waypoints, u = self.plan_cartesian(pose)
        start = self.forward_kinematics(waypoints[0])
        distance = float(np.linalg.norm(np.subtract(pose.position, start.position)))
        angle = quaternion_angle(start.orientation, normalize_quaternion(pose.orientation))
        cfg = self.config
        caps_v = [cfg.max_linear_speed * speed / distance if distance > 1e-6 else math.inf,
                  cfg.max_angular_speed * speed / angle if angle > 1e-6 else math.inf]
        caps_a = [cfg.max_linear_acceleration * speed**2 / distance if distance > 1e-6 else math.inf,
                  cfg.max_angular_acceleration * speed**2 / angle if angle > 1e-6 else math.inf]
        traj = joint_trajectory(waypoints, JOINT_VELOCITY * speed,
                                JOINT_ACCELERATION * cfg.acceleration_scale * speed**2, u,
                                s_dot_cap=min(caps_v), s_ddot_cap=min(caps_a))
        return self._run(_TrajectoryMotion(traj, cfg.joint_tolerance, cfg.settle_timeout,
                                           {"kind": "cartesian", "waypoints": len(waypoints)}),
                         stop_generation)

    def set_ee_velocity(self, linear: Sequence[float], angular_z: float = 0.0, frame: str = "base",
                        duration: float = 0.2) -> None:
        lin, wz, duration = validate_twist(linear, angular_z, frame, duration)
        if np.linalg.norm(lin) > self.config.max_linear_speed + 1e-9:
            raise MotionRefused(f"linear speed {np.linalg.norm(lin):.3f} m/s exceeds the limit of "
                                f"{self.config.max_linear_speed} m/s")
        if abs(wz) > self.config.max_angular_speed + 1e-9:
            raise MotionRefused(f"angular speed {abs(wz):.3f} rad/s exceeds the limit of "
                                f"{self.config.max_angular_speed} rad/s")

        def command() -> None:
            motion = self._motion
            if motion is not None and not isinstance(motion, _VelocityMotion):
                raise RobotBusy(f"the robot is busy with a {motion.kind} motion")
            if motion is None:
                motion = _VelocityMotion(self)
                self._start(motion)
            twist = np.concatenate([lin, [0.0, 0.0, wz]])
            if frame == "tool":
                _, quat = self._ee_link_state()
                rot = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
                twist = np.concatenate([rot @ lin, rot @ np.array([0.0, 0.0, wz])])
            motion.update(twist, self._sim_time + duration)

        self._call(command)

    def stop(self) -> None:
        self._stop_generation += 1
        if not self._running.is_set():
            return
        self._halted.clear()
        self._stop_requested.set()
        if threading.current_thread() is not self._thread:
            self._halted.wait(0.5)

    def wait(self, seconds: float) -> None:
        if seconds <= 0 or not self._running.is_set():
            return
        event = threading.Event()
        self._call(lambda: self._waiters.append((self._sim_time + seconds, event)))
        while not event.wait(0.5):
            if not self._running.is_set():
                return

    def wait_until_idle(self, timeout: float = 30.0) -> bool:
        deadline = time.monotonic() + timeout
        with self._idle_lock:
            self._idle_waiters += 1
        try:
            while time.monotonic() < deadline:
                motion = self._motion
                if motion is None:
                    return True
                motion.finished.wait(min(0.5, max(0.0, deadline - time.monotonic())))
            return self._motion is None
        finally:
            with self._idle_lock:
                self._idle_waiters -= 1

    def home(self, speed: float = 1.0) -> MotionResult:
        """Joint move to the ready pose."""
        return self.move_to_joints(READY_POSE, speed)

    # -- gripper ---------------------------------------------------------------------------
    def open_gripper(self, width: float | None = None) -> GripperResult:
        if width is None:
            width = 2 * FINGER_MAX
        (width,) = validate_finite([width], "gripper width")
        if not 0.0 <= width <= 2 * FINGER_MAX:
            raise MotionRefused(f"gripper width must be between 0 and {2 * FINGER_MAX} m, got {width}")
        return self._run_gripper(width)

    def close_gripper(self) -> GripperResult:
        return self._run_gripper(0.0)

    def _run_gripper(self, width: float) -> GripperResult:
        """A gripper motion to ``width``; one that stop() ended (before or while it ran) reports
        the width the fingers were left at too."""
        motion = _GripperMotion(width, self.config.gripper_force, self.config.gripper_speed)
        result = self._run(motion, self._stop_generation)
        if isinstance(result, GripperResult):
            return result
        state = self.get_state()
        return GripperResult(result.status, result.duration, result.details, width=state.gripper_width,
                             holding_object=state.holding_object)

    # -- camera ----------------------------------------------------------------------------
    def capture_frame(self, include_depth: bool = True, width: int | None = None,
                      height: int | None = None) -> CameraFrame:
        """Render the wrist camera as the scene is now (``width``/``height`` override the
        configured size)."""
        assert self._renderer is not None
        spec = self.config.camera
        w, h = width or spec.width, height or spec.height

        def snapshot():
            joints = [s[0]
                      for s in p.getJointStates(self.robot_body, range(11), physicsClientId=self._client)]
            poses = {b.key: p.getBasePositionAndOrientation(b.key, physicsClientId=self._client)
                     for b in self.scene.visual_bodies()}
            return (self.scene.version, self.scene.visual_bodies(), joints, poses,
                    self._ee_link_state(), self._sim_time)

        version, bodies, joints, poses, (pos, orn), t = self._call(snapshot)
        rgb, zbuf = self._renderer.render(version, bodies, joints, poses, spec.view_matrix(pos, orn),
                                          spec.projection_matrix(w, h), spec.light_direction(orn),
                                          w, h, include_depth)
        depth = spec.linear_depth(zbuf) if zbuf is not None else None
        return CameraFrame(rgb=rgb, depth=depth, time=t, ee_pose=Pose(tuple(pos), tuple(orn)))

    @property
    def renderer_name(self) -> str | None:
        return self._renderer.renderer_name if self._renderer else None

    def start_renderer(self) -> None:
        """Start the render process now instead of at the first frame."""
        assert self._renderer is not None
        self._renderer.start()

    # -- scene (simulator only) ------------------------------------------------------------
    def list_objects(self) -> list[ObjectInfo]:
        return self._call(self.scene.list)

    def fixtures(self) -> list[Fixture]:
        return self._call(self.scene.fixtures)

    def get_object(self, name: str) -> ObjectInfo:
        return self._call(lambda: self.scene.info(name))

    def add_object(self, kind: str, name: str | None = None, position: Sequence[float] | None = None,
                   yaw: float = 0.0, scale: float | None = None) -> ObjectInfo:
        return self._call(lambda: self.scene.add(kind, name=name, position=position, yaw=yaw, scale=scale))

    def remove_object(self, name: str) -> None:
        self._call(lambda: self.scene.remove(name))

    def set_object_pose(self, name: str, position: Sequence[float], yaw: float | None = None,
                        orientation: Sequence[float] | None = None) -> ObjectInfo:
        return self._call(lambda: self.scene.set_pose(name, position, yaw=yaw, orientation=orientation))

    def randomize_object(self, name: str, x_range=None, y_range=None,
                         yaw_range=(-math.pi, math.pi), seed: int | None = None) -> ObjectInfo:
        return self._call(lambda: self.scene.randomize(name, x_range, y_range, yaw_range, seed))

    def reset_scene(self, preset: str = "default") -> list[ObjectInfo]:
        return self._call(lambda: self.scene.reset(preset))

    @property
    def bin_center(self) -> tuple[float, float, float]:
        return self.scene.bin_center

    # -- checks ----------------------------------------------------------------------------
    def _check_joint_limits(self, q: np.ndarray) -> None:
        if not within_joint_limits(q):
            bad = [f"joint {i + 1} = {v:.3f} rad is outside [{lo:.4f}, {hi:.4f}]"
                   for i, (v, lo, hi) in enumerate(zip(q, JOINT_LOWER, JOINT_UPPER, strict=False))
                   if not lo <= v <= hi]
            raise MotionRefused("; ".join(bad))

    def _check_workspace(self, position, what: str) -> None:
        ws = self.config.workspace
        if not ws.contains(position):
            raise MotionRefused(f"{what} leaves the workspace: {ws.describe_violation(position)}")


def _check_speed(speed: float) -> float:
    return validate_speed(speed)


def _data_file(relative: str) -> str:
    import os

    return os.path.join(pybullet_data.getDataPath(), relative)
