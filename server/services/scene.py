"""Scene editing (simulator only): objects on the table, their poses, randomisation, presets."""

from __future__ import annotations

import math
from collections.abc import Sequence

from server.errors import Conflict, InvalidRequest, NotSupported
from sim_backend.robot import Robot, UnknownObject
from sim_backend.scene import OBJECT_LIBRARY, PRESETS, Fixture, ObjectInfo, ObjectSpec, SimulatedScene


class SceneService:
    def __init__(self, robot: Robot) -> None:
        self._robot = robot

    @property
    def _scene(self) -> SimulatedScene:
        if not isinstance(self._robot, SimulatedScene):
            raise NotSupported("this robot backend has no simulated scene to edit")
        return self._robot

    @staticmethod
    def library() -> list[ObjectSpec]:
        return list(OBJECT_LIBRARY.values())

    @staticmethod
    def presets() -> list[str]:
        return list(PRESETS)

    def objects(self) -> list[ObjectInfo]:
        return self._scene.list_objects()

    def fixtures(self) -> list[Fixture]:
        return self._scene.fixtures()

    def add(self, kind: str, name: str | None, position: Sequence[float] | None, yaw: float) -> ObjectInfo:
        scene = self._scene
        if name is not None and name in {o.name for o in scene.list_objects()}:
            raise Conflict(f"an object named {name!r} is already in the scene")
        try:
            return scene.add_object(kind, name=name, position=position, yaw=yaw)
        except UnknownObject as exc:  # a bad library name is an invalid body, not a missing resource
            raise InvalidRequest(str(exc)) from None

    def remove(self, name: str) -> None:
        self._scene.remove_object(name)

    def set_pose(self, name: str, position: Sequence[float], yaw: float | None,
                 orientation: Sequence[float] | None) -> ObjectInfo:
        return self._scene.set_object_pose(name, position, yaw=yaw, orientation=orientation)

    def randomize(self, name: str, x_range: Sequence[float] | None, y_range: Sequence[float] | None,
                  yaw_range: Sequence[float] | None, seed: int | None) -> ObjectInfo:
        return self._scene.randomize_object(
            name, x_range=x_range, y_range=y_range,
            yaw_range=yaw_range if yaw_range is not None else (-math.pi, math.pi), seed=seed,
        )

    def reset(self, preset: str) -> list[ObjectInfo]:
        if preset not in PRESETS:
            raise InvalidRequest(f"unknown preset {preset!r}: use one of {', '.join(PRESETS)}")
        return self._scene.reset_scene(preset)
