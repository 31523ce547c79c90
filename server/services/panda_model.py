"""The Panda's links for the 3D view: the URDF that the simulation loads (pybullet_data's
``franka_panda/panda.urdf``), its visual meshes as GLB, and forward kinematics of every link in
plain numpy, so that drawing the robot never touches a physics client.

Poses are 4x4 homogeneous transforms in the robot base frame, which is also the world frame
of the simulation (the base stands at the origin).
"""

from __future__ import annotations

import functools
import io
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet_data

from sim_backend.kinematics import PANDA_URDF

URDF_PATH = Path(pybullet_data.getDataPath()) / PANDA_URDF
EE_LINK_NAME = "panda_grasptarget"
"""The end-effector frame of :class:`sim_backend.robot.RobotState` (between the fingertips)."""
ARM_JOINT_NAMES = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINT_NAMES = ("panda_finger_joint1", "panda_finger_joint2")
"""Each finger opens by half the gripper width."""


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """URDF ``rpy``: fixed-axis X, then Y, then Z (``Rz @ Ry @ Rx``)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    t = 1.0 - c
    return np.array([[t * x * x + c, t * x * y - s * z, t * x * z + s * y],
                     [t * x * y + s * z, t * y * y + c, t * y * z - s * x],
                     [t * x * z - s * y, t * y * z + s * x, t * z * z + c]])


def _origin(element: ET.Element | None) -> np.ndarray:
    transform = np.eye(4)
    if element is not None:
        xyz = [float(v) for v in element.get("xyz", "0 0 0").split()]
        rpy = [float(v) for v in element.get("rpy", "0 0 0").split()]
        transform[:3, :3] = _rpy_matrix(*rpy)
        transform[:3, 3] = xyz
    return transform


def matrix_to_wxyz(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) of a rotation matrix (viser's order)."""
    m = rotation
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = (0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = ((m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s)
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s)
    norm = math.sqrt(sum(v * v for v in q))
    return tuple(float(v / norm) for v in q)  # type: ignore[return-value]


@dataclass(frozen=True)
class Joint:
    name: str
    kind: str  # "revolute", "prismatic" or "fixed"
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray


@dataclass(frozen=True)
class Visual:
    mesh: Path
    origin: np.ndarray
    """The mesh's pose in its link's frame."""


class PandaModel:
    """The URDF's kinematic tree and visuals; :meth:`link_poses` is its forward kinematics."""

    def __init__(self, urdf: Path = URDF_PATH) -> None:
        root = ET.parse(urdf).getroot()
        base = urdf.parent
        self.visuals: dict[str, list[Visual]] = {}
        for link in root.findall("link"):
            visuals = []
            for visual in link.findall("visual"):
                mesh = visual.find("geometry/mesh")
                if mesh is None:
                    continue
                filename = mesh.get("filename", "").removeprefix("package://")
                visuals.append(Visual(base / filename, _origin(visual.find("origin"))))
            self.visuals[link.get("name")] = visuals
        joints = []
        for joint in root.findall("joint"):
            axis = np.array([float(v) for v in joint.find("axis").get("xyz").split()]) \
                if joint.find("axis") is not None else np.zeros(3)
            joints.append(Joint(joint.get("name"), joint.get("type"), joint.find("parent").get("link"),
                                joint.find("child").get("link"), _origin(joint.find("origin")), axis))
        children = {j.child for j in joints}
        roots = [name for name in self.visuals if name not in children]
        if len(roots) != 1:
            raise ValueError(f"{urdf} has no single root link: {roots}")
        self.root = roots[0]
        # Parents before children, so that one pass computes every link's pose.
        self.joints: list[Joint] = []
        known = {self.root}
        pending = list(joints)
        while pending:
            ready = [j for j in pending if j.parent in known]
            if not ready:
                raise ValueError(f"{urdf}: joints {[j.name for j in pending]} hang off no known link")
            for joint in ready:
                self.joints.append(joint)
                known.add(joint.child)
                pending.remove(joint)

    def link_poses(self, joint_positions: Sequence[float],
                   gripper_width: float = 0.0) -> dict[str, np.ndarray]:
        """Every link's pose for the 7 arm joint angles (radians) and the gripper width (metres)."""
        values = dict(zip(ARM_JOINT_NAMES, map(float, joint_positions), strict=False))
        for name in FINGER_JOINT_NAMES:
            values[name] = max(0.0, float(gripper_width)) / 2.0
        poses = {self.root: np.eye(4)}
        for joint in self.joints:
            transform = poses[joint.parent] @ joint.origin
            value = values.get(joint.name, 0.0)
            if joint.kind in ("revolute", "continuous"):
                motion = np.eye(4)
                motion[:3, :3] = _axis_angle_matrix(joint.axis, value)
                transform = transform @ motion
            elif joint.kind == "prismatic":
                motion = np.eye(4)
                motion[:3, 3] = joint.axis * value
                transform = transform @ motion
            poses[joint.child] = transform
        return poses


@functools.lru_cache(maxsize=1)
def panda_model() -> PandaModel:
    return PandaModel()


@functools.cache
def mesh_glb(path: Path) -> bytes:
    """The mesh file (OBJ with its materials) as binary glTF, read once per process. Meshes
    without a material of their own (the base and the wrist) are drawn Franka white."""
    import trimesh

    mesh = trimesh.load(path, force="mesh")
    if not isinstance(mesh.visual, trimesh.visual.TextureVisuals):  # per vertex: per face needs scipy
        mesh.visual = trimesh.visual.ColorVisuals(
            mesh, vertex_colors=np.tile(np.array([235, 235, 235, 255], np.uint8), (len(mesh.vertices), 1)))
    with io.BytesIO() as buffer:
        mesh.export(buffer, file_type="glb")
        return buffer.getvalue()
