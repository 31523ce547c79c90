"""Request and response bodies of the scene endpoints (:mod:`server.api.routes.scene`)."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, Field, FiniteFloat, field_validator, model_validator

from server.api.schemas.common import (
    ObjectName,
    Quaternion,
    Range,
    RequestModel,
    check_range,
    unit_quaternion,
)
from sim_backend.scene import Fixture, ObjectInfo, ObjectSpec


class SceneObjectOut(BaseModel):
    name: str
    kind: str
    description: str
    position: list[float] = Field(description="URDF base frame position")
    orientation: list[float]
    yaw: float
    center: list[float] = Field(description="centre of the geometry's bounding box")
    size: list[float] = Field(description="extent along the object's own axes, metres")
    aabb_min: list[float]
    aabb_max: list[float]
    off_table: bool = Field(description="its lowest point is below the table top or its centre beyond "
                            "the table's edge: it fell, and no replay will find it")

    @classmethod
    def from_info(cls, info: ObjectInfo) -> SceneObjectOut:
        return cls(name=info.name, kind=info.kind, description=info.description,
                   position=list(info.pose.position), orientation=list(info.pose.orientation),
                   yaw=info.yaw, center=list(info.center), size=list(info.size),
                   aabb_min=list(info.aabb_min), aabb_max=list(info.aabb_max), off_table=info.off_table)


class FixtureOut(BaseModel):
    """A fixed body of the workcell, robot base frame, metres."""

    name: str = Field(description="table or bin")
    urdf: str
    position: list[float] = Field(description="URDF base frame position")
    orientation: list[float] = Field(description="quaternion x, y, z, w")
    aabb_min: list[float] = Field(description="the box it fills: lower corner")
    aabb_max: list[float]

    @classmethod
    def from_fixture(cls, fixture: Fixture) -> FixtureOut:
        return cls(name=fixture.name, urdf=fixture.urdf, position=list(fixture.pose.position),
                   orientation=list(fixture.pose.orientation), aabb_min=list(fixture.aabb_min),
                   aabb_max=list(fixture.aabb_max))


class LibraryEntryOut(BaseModel):
    name: str
    description: str
    urdf: str
    scale: float

    @classmethod
    def from_spec(cls, spec: ObjectSpec) -> LibraryEntryOut:
        return cls(name=spec.name, description=spec.description, urdf=spec.urdf, scale=spec.scale)


class LibraryOut(BaseModel):
    objects: list[LibraryEntryOut]
    presets: list[str]


class AddObjectRequest(RequestModel):
    kind: str = Field(min_length=1, description="library name, or path to a .urdf file")
    name: ObjectName | None = None
    position: Annotated[list[FiniteFloat], Field(min_length=2, max_length=3)] | None = Field(
        None, description="[x, y] (resting on the table) or [x, y, z]; default a random free spot")
    yaw: FiniteFloat = 0.0


class ObjectPoseRequest(RequestModel):
    position: Annotated[list[FiniteFloat], Field(min_length=2, max_length=3)]
    yaw: FiniteFloat | None = None
    orientation: Quaternion | None = None

    _unit = field_validator("orientation")(unit_quaternion)

    @model_validator(mode="after")
    def _yaw_or_orientation(self) -> ObjectPoseRequest:
        if self.yaw is not None and self.orientation is not None:
            raise ValueError("give either yaw or orientation, not both")
        return self


class RandomizeRequest(RequestModel):
    x_range: Range | None = None
    y_range: Range | None = None
    yaw_range: Range | None = None
    seed: int | None = Field(None, ge=0)

    _ordered = field_validator("x_range", "y_range", "yaw_range")(check_range)


class ResetSceneRequest(RequestModel):
    preset: str = "default"
