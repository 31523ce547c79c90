"""Franka Panda model constants and inverse kinematics on a kinematics-only copy of the robot.

pybullet's null-space IK alone leaves up to a few centimetres of error on some poses; two plain
IK refinements started from its answer bring it to well under a millimetre. Every solution is
checked by forward kinematics before anyone moves to it. The solver has its own physics client,
so planning never touches (or waits for) the simulation that the physics thread steps.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np
import pybullet as p
import pybullet_data

from sim_backend.robot import MotionRefused, Pose
from sim_backend.trajectories import quaternion_angle

PANDA_URDF = "franka_panda/panda.urdf"
ARM_JOINTS = tuple(range(7))
FINGER_JOINTS = (9, 10)
EE_LINK = 11  # panda_grasptarget, between the fingertips
HAND_LINK = 8

# Franka's documented limits (the URDF's hard limits are a little wider).
JOINT_LOWER = np.array([-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973])
JOINT_UPPER = np.array([2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973])
JOINT_VELOCITY = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
JOINT_ACCELERATION = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])
JOINT_TORQUE = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
READY_POSE = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])
"""The "ready" configuration: gripper pointing straight down about 0.49 m above the table."""
FINGER_MAX = 0.04  # per finger, metres

# A solution is accepted only if forward kinematics lands this close to the target.
POSITION_TOLERANCE = 0.0005  # metres
ANGLE_TOLERANCE = math.radians(0.25)


@dataclass(frozen=True)
class Workspace:
    """Axis-aligned box, base frame, that the end effector (grasp point) must stay inside."""

    lower: tuple[float, float, float] = (0.15, -0.65, 0.012)
    upper: tuple[float, float, float] = (0.85, 0.65, 0.85)

    def contains(self, position, margin: float = 1e-6) -> bool:
        return all(lo - margin <= v <= hi + margin
                   for v, lo, hi in zip(position, self.lower, self.upper, strict=False))

    def clamp(self, position) -> np.ndarray:
        return np.clip(np.asarray(position, float), self.lower, self.upper)

    def describe_violation(self, position) -> str:
        parts = []
        for axis, v, lo, hi in zip("xyz", position, self.lower, self.upper, strict=False):
            if v < lo or v > hi:
                parts.append(f"{axis} = {v:.3f} m is outside [{lo:.3f}, {hi:.3f}]")
        return "; ".join(parts)


class PandaKinematics:
    """IK / FK for the Panda's grasp point. Thread-safe (one lock around its own client)."""

    def __init__(self, rest_pose: np.ndarray = READY_POSE) -> None:
        self.rest_pose = np.asarray(rest_pose, float)
        self._lock = threading.Lock()
        self._client = p.connect(p.DIRECT)
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self._client)
        self._body = p.loadURDF(PANDA_URDF, useFixedBase=True, physicsClientId=self._client)
        self._ranges = (JOINT_UPPER - JOINT_LOWER).tolist()

    def close(self) -> None:
        with self._lock:
            if self._client is not None:
                p.disconnect(self._client)
                self._client = None

    # -- forward ---------------------------------------------------------------------------
    def forward(self, q) -> Pose:
        with self._lock:
            return self._forward_locked(q)

    def _forward_locked(self, q) -> Pose:
        self._set_locked(q)
        state = p.getLinkState(self._body, EE_LINK, computeForwardKinematics=True,
                               physicsClientId=self._client)
        return Pose(tuple(state[4]), tuple(state[5]))

    def _set_locked(self, q) -> None:
        for j, v in zip(ARM_JOINTS, q, strict=False):
            p.resetJointState(self._body, j, float(v), physicsClientId=self._client)

    # -- inverse ---------------------------------------------------------------------------
    def inverse(self, pose: Pose, seed, null_space: bool = True) -> np.ndarray:
        """Joint angles that put the grasp point at ``pose``, near ``seed``.

        Raises :class:`MotionRefused` if no solution within the joint limits lands within the
        tolerances of the target.
        """
        with self._lock:
            q, err_pos, err_ang = self._solve_locked(pose, np.asarray(seed, float), null_space)
        if err_pos > POSITION_TOLERANCE or err_ang > ANGLE_TOLERANCE:
            raise MotionRefused(
                f"pose {_fmt(pose.position)} is out of reach: the closest solution misses it by "
                f"{err_pos * 1000:.1f} mm and {math.degrees(err_ang):.2f} deg"
            )
        return q

    def _solve_locked(self, pose: Pose, seed: np.ndarray, null_space: bool):
        pos, orn = list(pose.position), list(pose.orientation)
        self._set_locked(seed)
        kwargs = dict(maxNumIterations=100, residualThreshold=1e-6, physicsClientId=self._client)
        if null_space:
            sol = p.calculateInverseKinematics(
                self._body, EE_LINK, pos, orn,
                lowerLimits=JOINT_LOWER.tolist() + [0, 0], upperLimits=JOINT_UPPER.tolist() + [0.04, 0.04],
                jointRanges=self._ranges + [0.04, 0.04], restPoses=self.rest_pose.tolist() + [0.02, 0.02],
                **kwargs,
            )
        else:
            sol = p.calculateInverseKinematics(self._body, EE_LINK, pos, orn, **kwargs)
        q = np.clip(np.array(sol[:7]), JOINT_LOWER, JOINT_UPPER)
        best = None
        for _ in range(3):  # plain IK refinements from the current answer
            reached = self._forward_locked(q)
            err_pos = float(np.linalg.norm(np.subtract(reached.position, pos)))
            err_ang = quaternion_angle(reached.orientation, orn)
            if best is None or err_pos + 0.1 * err_ang < best[1] + 0.1 * best[2]:
                best = (q.copy(), err_pos, err_ang)
            if err_pos < POSITION_TOLERANCE / 10 and err_ang < ANGLE_TOLERANCE / 10:
                break
            sol = p.calculateInverseKinematics(self._body, EE_LINK, pos, orn, **kwargs)
            q = np.clip(np.array(sol[:7]), JOINT_LOWER, JOINT_UPPER)
        return best


def within_joint_limits(q, margin: float = 0.0) -> bool:
    q = np.asarray(q)
    return bool(np.all(q >= JOINT_LOWER + margin) and np.all(q <= JOINT_UPPER - margin))


def _fmt(v) -> str:
    return "(" + ", ".join(f"{x:.3f}" for x in v) + ")"
