"""Time parameterisation of motions: pure numpy, no simulator.

Both trajectories here are driven by one scalar path parameter ``s`` going from 0 to 1 along a
trapezoidal velocity profile, so every joint (or the end effector) starts and stops together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TrapezoidProfile:
    """``s(t)`` from 0 to 1 with peak rate ``s_dot`` and acceleration ``s_ddot`` (a triangle when
    the distance is too short to reach the peak rate)."""

    s_dot: float
    s_ddot: float

    @property
    def _ramp(self) -> tuple[float, float]:
        t_acc = self.s_dot / self.s_ddot
        s_acc = 0.5 * self.s_ddot * t_acc**2
        if 2 * s_acc > 1.0:  # triangle profile
            t_acc = math.sqrt(1.0 / self.s_ddot)
            s_acc = 0.5
        return t_acc, s_acc

    @property
    def duration(self) -> float:
        t_acc, s_acc = self._ramp
        peak = self.s_ddot * t_acc
        return 2 * t_acc + (1.0 - 2 * s_acc) / peak

    def sample(self, t: float) -> tuple[float, float]:
        """``(s, ds/dt)`` at time ``t`` (clamped to the profile)."""
        t_acc, s_acc = self._ramp
        peak = self.s_ddot * t_acc
        total = self.duration
        if t <= 0:
            return 0.0, 0.0
        if t >= total:
            return 1.0, 0.0
        if t < t_acc:
            return 0.5 * self.s_ddot * t * t, self.s_ddot * t
        if t <= total - t_acc:
            return s_acc + peak * (t - t_acc), peak
        r = total - t
        return 1.0 - 0.5 * self.s_ddot * r * r, self.s_ddot * r


def profile_for(distances: np.ndarray, v_max: np.ndarray, a_max: np.ndarray) -> TrapezoidProfile:
    """The fastest common profile that keeps every coordinate within its velocity and
    acceleration limit, given how far each coordinate travels over the whole path."""
    d = np.abs(np.asarray(distances, dtype=float))
    with np.errstate(divide="ignore"):
        s_dot = float(np.min(np.where(d > 1e-12, np.asarray(v_max) / d, np.inf)))
        s_ddot = float(np.min(np.where(d > 1e-12, np.asarray(a_max) / d, np.inf)))
    if not math.isfinite(s_dot):  # nothing moves
        s_dot, s_ddot = 1e3, 1e6
    return TrapezoidProfile(s_dot, s_ddot)


@dataclass(frozen=True)
class JointTrajectory:
    """A piecewise-linear joint-space path through ``waypoints`` (N x 7), timed by ``profile``.

    A joint move has two waypoints (straight line in joint space); a Cartesian move has one
    waypoint per few millimetres of the end-effector line, each from IK, so interpolating between
    them keeps the end effector on the line.
    """

    waypoints: np.ndarray
    profile: TrapezoidProfile
    cumulative: np.ndarray
    """Path parameter ``s`` at each waypoint (0 ... 1)."""

    @property
    def duration(self) -> float:
        return self.profile.duration

    @property
    def goal(self) -> np.ndarray:
        return self.waypoints[-1]

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and velocities at time ``t``."""
        s, s_dot = self.profile.sample(t)
        i = int(np.searchsorted(self.cumulative, s, side="right") - 1)
        i = min(max(i, 0), len(self.waypoints) - 2)
        span = self.cumulative[i + 1] - self.cumulative[i]
        a = 0.0 if span <= 0 else (s - self.cumulative[i]) / span
        q0, q1 = self.waypoints[i], self.waypoints[i + 1]
        q = q0 + a * (q1 - q0)
        dq_ds = (q1 - q0) / span if span > 0 else np.zeros_like(q0)
        return q, dq_ds * s_dot


def joint_trajectory(
    waypoints: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    path_s: np.ndarray | None = None,
    s_dot_cap: float = math.inf,
    s_ddot_cap: float = math.inf,
) -> JointTrajectory:
    """Time a joint path so no joint exceeds its limits.

    ``path_s`` gives the path parameter of each waypoint (default: uniform). The profile is sized
    by the worst segment: each segment's joint change per unit of ``s`` must respect ``v_max``
    at the peak rate. ``s_dot_cap`` / ``s_ddot_cap`` add limits of their own (the end
    effector's linear and angular speed for a Cartesian line).
    """
    waypoints = np.asarray(waypoints, dtype=float)
    if len(waypoints) < 2:
        waypoints = np.vstack([waypoints, waypoints])
    if path_s is None:
        path_s = np.linspace(0.0, 1.0, len(waypoints))
    path_s = np.asarray(path_s, dtype=float)
    spans = np.diff(path_s)
    deltas = np.diff(waypoints, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        rates = np.where(spans[:, None] > 0, np.abs(deltas) / spans[:, None], 0.0)
    # Joint travel "per unit s" for the worst segment of each joint bounds the profile.
    worst = rates.max(axis=0)
    profile = profile_for(worst, v_max, a_max)
    profile = TrapezoidProfile(min(profile.s_dot, s_dot_cap), min(profile.s_ddot, s_ddot_cap))
    return JointTrajectory(waypoints, profile, path_s)


def slerp(q0: np.ndarray, q1: np.ndarray, t: float) -> np.ndarray:
    """Spherical interpolation of unit quaternions (x, y, z, w), shortest way round."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    dot = float(q0 @ q1)
    if dot < 0:
        q1, dot = -q1, -dot
    if dot > 0.9995:
        q = q0 + t * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = math.acos(min(dot, 1.0))
    return (math.sin((1 - t) * theta) * q0 + math.sin(t * theta) * q1) / math.sin(theta)


def quaternion_angle(q0, q1) -> float:
    """Rotation angle between two unit quaternions, radians."""
    dot = abs(float(np.dot(q0, q1)))
    return 2 * math.acos(min(1.0, dot))
