"""The simulated workcell: table, bin (tray) and a library of graspable objects.

A :class:`Scene` operates on one pybullet client and must only be used by the thread that owns
that client (the physics thread of :class:`~sim_backend.sim_panda.SimPanda`). It also keeps a
description of every visible body (:class:`VisualBody`) so that a renderer in another process
can mirror the scene.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
import pybullet as p
import pybullet_data

from sim_backend.robot import MotionRefused, Pose, UnknownObject, scaled_to_unit_length

# The table's top surface is the plane z = TABLE_TOP in the robot base frame.
TABLE_TOP = 0.001
TABLE_URDF = "table/table.urdf"
TABLE_POSITION = (0.5, 0.0, -0.625)
BIN_URDF = "tray/traybox.urdf"
BIN_SCALE = 0.5
BIN_POSITION = (0.5, -0.42, TABLE_TOP)


@dataclass(frozen=True)
class ObjectSpec:
    """A graspable object of the library.

    Sizes are after ``scale``; every object's narrow side fits the open Panda gripper (about
    6.5 cm between the fingers).
    """

    name: str
    urdf: str
    """Path relative to pybullet_data, or absolute."""
    scale: float = 1.0
    rgba: tuple[float, float, float, float] | None = None
    """Colour override, so that objects are distinct in the wrist camera."""
    mass: float | None = None
    rest_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Orientation (roll, pitch, yaw) in which the object rests stably on the table; placement
    yaws are applied on top of it (the duck's mesh, for one, is modelled lying on its side)."""
    description: str = ""


OBJECT_LIBRARY: dict[str, ObjectSpec] = {
    spec.name: spec
    for spec in [
        ObjectSpec("mug", "objects/mug.urdf", 0.6, mass=0.15, description="red mug with a handle"),
        ObjectSpec("duck", "duck_vhacd.urdf", 0.7, rest_rpy=(math.pi / 2, 0.0, 0.0),
                   description="yellow rubber duck"),
        ObjectSpec("lego", "lego/lego.urdf", 1.0, rgba=(0.1, 0.7, 0.75, 1.0),
                   description="teal 2x2 lego brick"),
        ObjectSpec("jenga", "jenga/jenga.urdf", 0.45, description="wooden jenga block, 6.8 x 2.3 x 1.4 cm"),
        ObjectSpec("cube", "cube_small.urdf", 1.0, rgba=(0.95, 0.55, 0.1, 1.0),
                   description="orange 5 cm cube"),
        ObjectSpec("teddy", "teddy_vhacd.urdf", 0.7, rest_rpy=(-0.17, -0.037, 0.0),
                   description="teddy bear"),
        ObjectSpec("blob_purple", "random_urdfs/005/005.urdf", 0.45,
                   description="purple stepped block (random_urdfs 005)"),
        ObjectSpec("blob_mauve", "random_urdfs/028/028.urdf", 0.45,
                   description="mauve T-shaped block (random_urdfs 028)"),
        ObjectSpec("blob_green", "random_urdfs/032/032.urdf", 0.45,
                   description="green H-shaped block (random_urdfs 032)"),
    ]
}

OWN_OBJECTS = Path(__file__).parent / "objects"
HELD_OUT_OBJECTS = {
    "mug_blue": "blue mug with a handle (held-out set)",
    "tape_roll": "roll of tape, a ring 6 cm across (held-out set)",
    "dispenser": "soap dispenser with a pump and nozzle (held-out set)",
    "screwdriver": "screwdriver lying down, red handle (held-out set)",
    "stapler": "stapler, 15 cm long (held-out set)",
    "marker": "marker with a green cap (held-out set)",
    "wire_clipper": "wire clipper, yellow grips (held-out set)",
    "can": "standing can with a red label (held-out set; round)",
    "puck": "dark puck with an orange ring on top (held-out set; round)",
}
"""Objects no controller, network or threshold is tuned on (``sim_backend/objects/make_heldout.py``
built them once): generality is judged on them, reported apart from the bench's objects."""
OBJECT_LIBRARY["spool"] = ObjectSpec("spool", str(OWN_OBJECTS / "spool.urdf"), 1.0,
                                     description="purple spool 5.2 cm across with a white core (round)")
OBJECT_LIBRARY.update({name: ObjectSpec(name, str(OWN_OBJECTS / f"{name}.urdf"), 1.0, description=description)
                       for name, description in HELD_OUT_OBJECTS.items()})

# Presets: lists of (library name, x, y, yaw) placed on the table.
PRESETS: dict[str, list[tuple[str, float, float, float]]] = {
    "empty": [],
    "default": [("mug", 0.55, 0.18, 0.0), ("duck", 0.45, 0.0, 0.5), ("lego", 0.62, -0.05, 0.3)],
    "single": [("lego", 0.5, 0.05, 0.0)],
    "all": [
        (name, 0.36 + 0.14 * (i % 3), -0.02 + 0.14 * (i // 3), 0.0)
        for i, name in enumerate(n for n in OBJECT_LIBRARY if n not in HELD_OUT_OBJECTS)
    ],
    "heldout": [
        (name, 0.36 + 0.14 * (i % 3), -0.02 + 0.14 * (i // 3), 0.0)
        for i, name in enumerate(HELD_OUT_OBJECTS)
    ],
}

# Where objects may be placed or randomised: on the table, clear of the robot base and the bin.
PLACEMENT_REGION = {"x": (0.3, 0.75), "y": (-0.2, 0.35)}


@dataclass(frozen=True)
class VisualBody:
    """What a renderer needs to reproduce one body: where it comes from and how it looks."""

    key: int
    urdf: str
    scale: float
    fixed: bool
    rgba: tuple[float, float, float, float] | None = None


@dataclass
class SceneObject:
    name: str
    kind: str
    """Library name, or the URDF path for objects added by path."""
    body: int
    spec: ObjectSpec
    local_aabb: tuple[np.ndarray, np.ndarray]
    """Axis-aligned box of the geometry relative to the base position, at yaw 0 in the rest
    orientation: the object's own x, y, z axes."""
    rest_orientation: tuple[float, float, float, float]


@dataclass(frozen=True)
class ObjectInfo:
    """A scene object as the API reports it."""

    name: str
    kind: str
    pose: Pose
    """Pose of the object's URDF base frame."""
    yaw: float
    aabb_min: tuple[float, float, float]
    aabb_max: tuple[float, float, float]
    size: tuple[float, float, float]
    """Extent of the geometry along the object's own x, y, z axes, metres."""
    center: tuple[float, float, float]
    """Centre of the geometry's box (not the URDF origin, which is offset for some meshes)."""
    description: str = ""
    off_table: bool = False
    """Its lowest point is below the table top, or its centre beyond the table's edge: it fell."""

    def top_down_grasp(self) -> tuple[tuple[float, float, float], float]:
        """An oracle grasp for scripts and tests: the grasp point (at the geometry's centre, not
        the URDF origin, which is offset for some meshes) and the gripper yaw that closes the
        fingers across the object's narrow horizontal side."""
        cx, cy, _ = self.center
        height = self.aabb_max[2] - self.aabb_min[2]
        z = max(self.aabb_max[2] - min(0.025, 0.5 * height), TABLE_TOP + 0.014)
        # The fingers close along the EE y axis; align it with the object's narrower horizontal axis.
        yaw = self.yaw + (math.pi / 2 if self.size[0] < self.size[1] else 0.0)
        return (cx, cy, z), yaw


@runtime_checkable
class SimulatedScene(Protocol):
    """What a robot backend with an editable scene offers (:class:`~sim_backend.sim_panda.SimPanda`
    does; a real arm does not). Scene edits move objects, never the arm."""

    def list_objects(self) -> list[ObjectInfo]: ...
    def fixtures(self) -> list[Fixture]: ...
    def get_object(self, name: str) -> ObjectInfo: ...
    def add_object(self, kind: str, name: str | None = None, position: Sequence[float] | None = None,
                   yaw: float = 0.0, scale: float | None = None) -> ObjectInfo: ...
    def remove_object(self, name: str) -> None: ...
    def set_object_pose(self, name: str, position: Sequence[float], yaw: float | None = None,
                        orientation: Sequence[float] | None = None) -> ObjectInfo: ...
    def randomize_object(self, name: str, x_range=None, y_range=None, yaw_range=(-math.pi, math.pi),
                         seed: int | None = None) -> ObjectInfo: ...
    def reset_scene(self, preset: str = "default") -> list[ObjectInfo]: ...


@dataclass(frozen=True)
class Fixture:
    """A fixed body of the workcell (the table, the bin), for scripts that plan around it."""

    name: str
    urdf: str
    pose: Pose
    """Pose of its URDF base frame (robot base frame)."""
    aabb_min: tuple[float, float, float]
    aabb_max: tuple[float, float, float]
    """The box it fills, all its links, robot base frame, metres."""


def resolve_urdf(urdf: str) -> str:
    """Absolute path of a URDF given relative to pybullet_data or as a path."""
    path = Path(urdf)
    if not path.is_absolute():
        path = Path(pybullet_data.getDataPath()) / urdf
    if not path.is_file() or path.suffix.lower() != ".urdf":
        raise MotionRefused(f"URDF not found (give a path to a .urdf file): {urdf}")
    return str(path)


class Scene:
    """Table, bin and objects in one pybullet client."""

    def __init__(self, client: int, rng: np.random.Generator | None = None) -> None:
        self.client = client
        self.rng = rng or np.random.default_rng()
        self.objects: dict[str, SceneObject] = {}
        self.static_bodies: list[VisualBody] = []
        self.version = 0
        """Bumped whenever a body is added or removed, so renderers know to rebuild."""
        self._table: Fixture | None = None

    # -- construction ----------------------------------------------------------------------
    def build_static(self) -> None:
        table = p.loadURDF(TABLE_URDF, TABLE_POSITION, useFixedBase=True,
                           physicsClientId=self.client)
        tray = p.loadURDF(BIN_URDF, BIN_POSITION, globalScaling=BIN_SCALE, useFixedBase=True,
                          physicsClientId=self.client)
        self.table_body, self.bin_body = table, tray
        self.static_bodies = [
            VisualBody(table, TABLE_URDF, 1.0, True),
            VisualBody(tray, BIN_URDF, BIN_SCALE, True),
        ]
        self.version += 1

    @property
    def bin_center(self) -> tuple[float, float, float]:
        return (BIN_POSITION[0], BIN_POSITION[1], TABLE_TOP)

    def visual_bodies(self) -> list[VisualBody]:
        return self.static_bodies + [
            VisualBody(o.body, resolve_urdf(o.spec.urdf), o.spec.scale, False, o.spec.rgba)
            for o in self.objects.values()
        ]

    # -- objects ---------------------------------------------------------------------------
    def add(
        self,
        kind: str,
        name: str | None = None,
        position: Sequence[float] | None = None,
        yaw: float = 0.0,
        scale: float | None = None,
    ) -> ObjectInfo:
        """Add a library object by name, or any URDF by path (relative to pybullet_data or
        absolute). Without a position it goes to a random free spot of the placement region;
        without a z it rests on the table."""
        if kind in OBJECT_LIBRARY:
            spec = OBJECT_LIBRARY[kind]
        elif kind.lower().endswith(".urdf"):
            spec = ObjectSpec(Path(kind).stem, resolve_urdf(kind))
        else:
            raise UnknownObject(
                f"unknown object {kind!r}: use a library name ({', '.join(OBJECT_LIBRARY)}) "
                "or a path to a .urdf file"
            )
        if scale is not None:
            if not (math.isfinite(scale) and 0.05 <= scale <= 5.0):
                raise MotionRefused(f"scale must be between 0.05 and 5, got {scale}")
            spec = replace(spec, scale=scale)
        name = name or self._free_name(spec.name)
        if name in self.objects:
            raise MotionRefused(f"an object named {name!r} is already in the scene")
        rest = p.getQuaternionFromEuler(spec.rest_rpy)
        body = p.loadURDF(resolve_urdf(spec.urdf), [0, 0, 2.0], rest, globalScaling=spec.scale,
                          physicsClientId=self.client)
        if spec.rgba is not None:
            p.changeVisualShape(body, -1, rgbaColor=spec.rgba, physicsClientId=self.client)
        dyn = {"lateralFriction": 1.0, "spinningFriction": 0.002, "rollingFriction": 0.0001}
        if spec.mass is not None:
            dyn["mass"] = spec.mass
        p.changeDynamics(body, -1, **dyn, physicsClientId=self.client)
        base_pos, _ = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        lo, hi = (np.array(v) for v in p.getAABB(body, -1, physicsClientId=self.client))
        local = (lo - np.array(base_pos), hi - np.array(base_pos))
        self.objects[name] = SceneObject(name, kind, body, spec, local, tuple(rest))
        self.version += 1
        try:
            if position is None:
                self.randomize(name)
            else:
                self.set_pose(name, position, yaw=yaw)
        except Exception:
            self.remove(name)
            raise
        return self.info(name)

    def remove(self, name: str) -> None:
        obj = self._get(name)
        p.removeBody(obj.body, physicsClientId=self.client)
        del self.objects[name]
        self.version += 1

    def clear(self) -> None:
        for name in list(self.objects):
            self.remove(name)

    def reset(self, preset: str = "default") -> list[ObjectInfo]:
        if preset not in PRESETS:
            raise UnknownObject(f"unknown preset {preset!r}: use one of {', '.join(PRESETS)}")
        self.clear()
        for kind, x, y, yaw in PRESETS[preset]:
            self.add(kind, position=(x, y), yaw=yaw)
        return self.list()

    def set_pose(
        self,
        name: str,
        position: Sequence[float],
        yaw: float | None = None,
        orientation: Sequence[float] | None = None,
    ) -> ObjectInfo:
        """Place an object. ``position`` is (x, y) or (x, y, z); without z the object rests on
        the table. Give either a yaw (radians about z) or a full quaternion (x, y, z, w)."""
        obj = self._get(name)
        values = [float(v) for v in position]
        if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
            raise MotionRefused(f"position must be 2 or 3 finite numbers, got {list(position)}")
        if orientation is not None:
            quat = [float(v) for v in orientation]
            finite = len(quat) == 4 and all(math.isfinite(v) for v in quat)
            unit, norm = scaled_to_unit_length(quat) if finite else ((), 0.0)
            if norm < 1e-6:
                raise MotionRefused(f"orientation must be a non-zero quaternion (x, y, z, w): {quat}")
            quat = list(unit)
        else:
            yaw = 0.0 if yaw is None else float(yaw)
            if not math.isfinite(yaw):
                raise MotionRefused("yaw must be finite")
            _, quat = p.multiplyTransforms([0, 0, 0], p.getQuaternionFromEuler([0, 0, yaw]),
                                           [0, 0, 0], obj.rest_orientation)
            quat = list(quat)
        x, y = values[0], values[1]
        if not (-1.0 <= x <= 1.5 and -1.0 <= y <= 1.0):
            raise MotionRefused(f"position ({x:.3f}, {y:.3f}) is off the table")
        if len(values) == 3:
            z = values[2]
            if not (TABLE_TOP - 0.05 <= z <= 1.5):
                raise MotionRefused(f"z = {z:.3f} m is below the table or too high")
        else:
            z = self._resting_z(obj, quat)
        p.resetBasePositionAndOrientation(obj.body, [x, y, z], quat, physicsClientId=self.client)
        p.resetBaseVelocity(obj.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)
        return self.info(name)

    def randomize(
        self,
        name: str,
        x_range: Sequence[float] | None = None,
        y_range: Sequence[float] | None = None,
        yaw_range: Sequence[float] = (-math.pi, math.pi),
        seed: int | None = None,
    ) -> ObjectInfo:
        """Place an object uniformly at random in the given ranges (default: the placement
        region, any yaw). A seed makes the placement reproducible."""
        rng = np.random.default_rng(seed) if seed is not None else self.rng
        ranges = {
            "x": tuple(x_range) if x_range is not None else PLACEMENT_REGION["x"],
            "y": tuple(y_range) if y_range is not None else PLACEMENT_REGION["y"],
            "yaw": tuple(yaw_range),
        }
        for axis, r in ranges.items():
            if len(r) != 2 or not all(math.isfinite(v) for v in r) or r[0] > r[1]:
                raise MotionRefused(f"{axis} range must be [low, high] with low <= high, got {list(r)}")
        x = rng.uniform(*ranges["x"])
        y = rng.uniform(*ranges["y"])
        yaw = rng.uniform(*ranges["yaw"])
        return self.set_pose(name, (x, y), yaw=yaw)

    # -- queries ---------------------------------------------------------------------------
    def info(self, name: str) -> ObjectInfo:
        obj = self._get(name)
        pos, orn = p.getBasePositionAndOrientation(obj.body, physicsClientId=self.client)
        lo, hi = p.getAABB(obj.body, -1, physicsClientId=self.client)
        size = tuple(float(v) for v in obj.local_aabb[1] - obj.local_aabb[0])
        # Yaw relative to the rest orientation: the heading of the object's own x axis.
        _, relative = p.multiplyTransforms([0, 0, 0], orn, [0, 0, 0],
                                           p.invertTransform([0, 0, 0], obj.rest_orientation)[1])
        rot = np.array(p.getMatrixFromQuaternion(relative)).reshape(3, 3)
        yaw = math.atan2(rot[1, 0], rot[0, 0])
        center = np.array(pos) + rot @ ((obj.local_aabb[0] + obj.local_aabb[1]) / 2)
        return ObjectInfo(
            name=name,
            kind=obj.kind,
            pose=Pose(tuple(pos), tuple(orn)),
            yaw=yaw,
            aabb_min=tuple(lo),
            aabb_max=tuple(hi),
            size=size,  # type: ignore[arg-type]
            center=tuple(float(v) for v in center),  # type: ignore[arg-type]
            description=obj.spec.description,
            off_table=self._off_table(lo, center),
        )

    def list(self) -> list[ObjectInfo]:
        return [self.info(name) for name in self.objects]

    def fixtures(self) -> list[Fixture]:
        """The fixed bodies: the table and the bin."""
        result = []
        for name, body, urdf in (("table", self.table_body, TABLE_URDF), ("bin", self.bin_body, BIN_URDF)):
            pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
            lo, hi = p.getAABB(body, -1, physicsClientId=self.client)
            for link in range(p.getNumJoints(body, physicsClientId=self.client)):
                link_lo, link_hi = p.getAABB(body, link, physicsClientId=self.client)
                lo, hi = np.minimum(lo, link_lo), np.maximum(hi, link_hi)
            result.append(Fixture(name, urdf, Pose(tuple(pos), tuple(orn)), tuple(float(v) for v in lo),
                                  tuple(float(v) for v in hi)))
        return result

    def _off_table(self, lo: Sequence[float], center: Sequence[float]) -> bool:
        if self._table is None:  # fixed: measured once
            self._table = next(f for f in self.fixtures() if f.name == "table")
        table = self._table
        beyond = not (table.aabb_min[0] <= center[0] <= table.aabb_max[0]
                      and table.aabb_min[1] <= center[1] <= table.aabb_max[1])
        return beyond or lo[2] < TABLE_TOP - 0.01

    def name_of_body(self, body: int) -> str | None:
        for obj in self.objects.values():
            if obj.body == body:
                return obj.name
        return None

    def object_bodies(self) -> Iterable[int]:
        return (o.body for o in self.objects.values())

    # -- helpers ---------------------------------------------------------------------------
    def _get(self, name: str) -> SceneObject:
        try:
            return self.objects[name]
        except KeyError:
            known = ", ".join(self.objects) or "none"
            raise UnknownObject(f"no object named {name!r} in the scene (present: {known})") from None

    def _free_name(self, base: str) -> str:
        if base not in self.objects:
            return base
        i = 2
        while f"{base}_{i}" in self.objects:
            i += 1
        return f"{base}_{i}"

    def _resting_z(self, obj: SceneObject, quat: Sequence[float]) -> float:
        """Base height at which the rotated geometry's lowest point sits 1 mm above the table."""
        lo, hi = obj.local_aabb
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in (lo[2], hi[2])])
        # The box was measured in the rest orientation: rotate it by what ``quat`` adds to that.
        _, relative = p.multiplyTransforms([0, 0, 0], quat, [0, 0, 0],
                                           p.invertTransform([0, 0, 0], obj.rest_orientation)[1])
        rot = np.array(p.getMatrixFromQuaternion(relative)).reshape(3, 3)
        lowest = (corners @ rot.T)[:, 2].min()
        return TABLE_TOP + 0.001 - lowest


def library_names() -> list[str]:
    return list(OBJECT_LIBRARY)


def data_path() -> str:
    return pybullet_data.getDataPath()


__all__ = [
    "OBJECT_LIBRARY",
    "PRESETS",
    "PLACEMENT_REGION",
    "ObjectInfo",
    "ObjectSpec",
    "Scene",
    "TABLE_TOP",
    "VisualBody",
    "library_names",
    "data_path",
]
