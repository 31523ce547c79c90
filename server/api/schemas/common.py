"""What every schema module shares: the strict request base, the page of a paged list, and the
field types of poses, ranges, speeds and timestamps.

Every float of a request must be finite: NaN or infinity is rejected with a 422 that names the
field. Unknown fields are rejected too, so that a typo (``d_x``) never turns into a silent no-op.
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Generic, TypeVar

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, FiniteFloat, StringConstraints

from server.core.text import no_control_characters
from server.db.models import as_utc
from sim_backend.robot import MIN_SPEED, scaled_to_unit_length

Vector3 = Annotated[list[FiniteFloat], Field(min_length=3, max_length=3)]
Quaternion = Annotated[list[FiniteFloat], Field(min_length=4, max_length=4,
                                                 description="quaternion (x, y, z, w), not zero; "
                                                             "it is scaled to unit length")]
Range = Annotated[list[FiniteFloat], Field(min_length=2, max_length=2, description="[low, high]")]
Speed = Annotated[FiniteFloat, Field(ge=MIN_SPEED, le=1.0,
                                     description=f"in [{MIN_SPEED:g}, 1]: 1 is the robot's full speed")]
UtcDatetime = Annotated[datetime, AfterValidator(as_utc)]
"""A timestamp of a response: always with its zone (UTC), as OpenAPI's date-time requires."""


def _path_segment(value: str) -> str:
    if "/" in value or value in (".", ".."):
        raise ValueError("an object's name is part of its URL (/api/scene/objects/{name}): it must not "
                         "contain '/' nor be '.' or '..'")
    return value


ObjectName = Annotated[str, StringConstraints(min_length=1, max_length=64),
                       AfterValidator(no_control_characters), AfterValidator(_path_segment)]

Item = TypeVar("Item")


class RequestModel(BaseModel):
    """The base of every request body: unknown fields and non-finite floats are refused (422)."""

    model_config = ConfigDict(allow_inf_nan=False, extra="forbid")


class Page(BaseModel, Generic[Item]):
    """One page of a paged list (``?offset=&limit=``)."""

    items: list[Item]
    total: int = Field(description="items in all, on every page")
    offset: int | None = Field(None, description="where this page starts (0-based)")
    limit: int | None = Field(None, description="the most items a page holds")


def unit_quaternion(value: list[float] | None) -> list[float] | None:
    """The quaternion scaled to unit length (whatever the size of its components)."""
    if value is None:
        return None
    unit, norm = scaled_to_unit_length(value)
    if norm < 1e-6:
        raise ValueError("quaternion must not be zero")
    return list(unit)


def check_range(value: list[float] | None) -> list[float] | None:
    if value is not None and value[0] > value[1]:
        raise ValueError(f"range must be [low, high] with low <= high, got {value}")
    return value


def plain(value: Any) -> Any:
    """Motion details with numpy scalars and arrays turned into JSON types."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if hasattr(value, "tolist"):
        return value.tolist()
    return value
