"""Small quaternion helpers (x, y, z, w order, as everywhere in the project)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from sim_backend.robot import Pose, scaled_to_unit_length

Quaternion = tuple[float, float, float, float]

QUATERNION_TOLERANCE = 1e-3
"""How far from 1 the norm of a quaternion said to be a unit one may be (``| |q| - 1 |``)."""


def quaternion_multiply(a: Sequence[float], b: Sequence[float]) -> Quaternion:
    """The rotation ``a`` applied after ``b`` (Hamilton product ``a * b``)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def quaternion_about_z(angle: float) -> Quaternion:
    return (0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2))


def rotation_matrix(q: Sequence[float]) -> np.ndarray:
    (x, y, z, w), _ = scaled_to_unit_length(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def roll_pitch_yaw(q: Sequence[float]) -> tuple[float, float, float]:
    """Fixed-axis x-y-z angles (roll about x, then pitch about y, then yaw about z), as
    pybullet's ``getEulerFromQuaternion`` reports them."""
    m = rotation_matrix(q)
    pitch = math.asin(max(-1.0, min(1.0, -m[2, 0])))
    if abs(m[2, 0]) < 1 - 1e-9:
        roll = math.atan2(m[2, 1], m[2, 2])
        yaw = math.atan2(m[1, 0], m[0, 0])
    else:  # gimbal lock: put all of the rotation into yaw
        roll = 0.0
        yaw = math.atan2(-m[0, 1], m[1, 1])
    return roll, pitch, yaw


def quaternion_conjugate(q: Sequence[float]) -> Quaternion:
    """The inverse rotation of a unit quaternion."""
    return (-q[0], -q[1], -q[2], q[3])


def rotate_vector(q: Sequence[float], v: Sequence[float]) -> np.ndarray:
    """``v`` rotated by the unit quaternion ``q`` (``q v q*``)."""
    return np.asarray(quaternion_multiply(quaternion_multiply(q, (*v, 0.0)), quaternion_conjugate(q))[:3])


def turned_about_approach(reference: Sequence[float], now: Sequence[float]) -> float:
    """How far the end effector at orientation ``now`` is turned about its approach (z) axis from
    ``reference``, rad in (-pi, pi] (right-handed about the approach axis)."""
    x_ref, x_now = rotate_vector(reference, (1.0, 0.0, 0.0)), rotate_vector(now, (1.0, 0.0, 0.0))
    z_now = rotate_vector(now, (0.0, 0.0, 1.0))
    return math.atan2(float(np.dot(np.cross(x_ref, x_now), z_now)), float(np.dot(x_ref, x_now)))


def relative_target(hover: Pose, target: Pose, now: Pose) -> Pose:
    """The demonstrated motion ``hover -> target``, expressed in the hover pose's end-effector
    frame, applied to the end effector at ``now`` (poses in the base frame)."""
    q_hover, q_now = np.asarray(hover.orientation), np.asarray(now.orientation)
    offset = rotate_vector(quaternion_conjugate(q_hover), np.subtract(target.position, hover.position))
    turn = quaternion_multiply(quaternion_conjugate(q_hover), np.asarray(target.orientation))
    position = np.asarray(now.position) + rotate_vector(q_now, offset)
    orientation = np.asarray(quaternion_multiply(q_now, turn))
    orientation /= np.linalg.norm(orientation)
    return Pose(tuple(float(v) for v in position), tuple(float(v) for v in orientation))
