"""Request and response bodies of the replay endpoints (:mod:`server.api.routes.replays`)."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field

from server.api.schemas.common import Page, RequestModel, UtcDatetime
from server.db.models import ReplayRun
from sim_backend.robot import MIN_SPEED


class ReplayRequest(RequestModel):
    first: int | None = Field(None, ge=0, description="first step position (default 0)")
    last: int | None = Field(None, ge=0, description="last step position, inclusive (default: the last)")
    speed: float = Field(1.0, ge=MIN_SPEED, le=1, description="fraction of the speed limits")
    controllers: dict[int, str] = Field(default_factory=dict,
                                        description="step id -> controller, for this run only")
    controllers_by_position: dict[int, str] = Field(
        default_factory=dict, description="step position (0-based, as first/last) -> controller, for this "
        "run only; a step named in both by id and by position must get the same controller")


class StepReplayRequest(RequestModel):
    speed: float = Field(1.0, ge=MIN_SPEED, le=1)
    controller: str | None = Field(None, description="controller for this run (default: the step's)")


class StepResultOut(BaseModel):
    index: int
    step_id: int | None
    action: str
    controller: str
    outcome: str
    duration: float
    holding_object: str | None = None
    error: str | None = None
    details: dict[str, Any] = {}
    wants_example: bool = Field(False, description="a pick that missed its object: record another "
                                "example of the step (POST .../examples), which retrains its model")


class ReplayRunOut(BaseModel):
    id: int
    demonstration_id: int | None
    status: str
    speed: float
    step_indices: list[int]
    controller_overrides: dict[str, str]
    current_index: int | None
    results: list[StepResultOut]
    error: str | None
    created_at: UtcDatetime
    finished_at: UtcDatetime | None

    @classmethod
    def from_row(cls, row: ReplayRun) -> ReplayRunOut:
        return cls(id=row.id, demonstration_id=row.demonstration_id, status=row.status, speed=row.speed,
                   step_indices=row.step_indices, controller_overrides=row.controller_overrides,
                   current_index=row.current_index, results=row.results, error=row.error,
                   created_at=row.created_at, finished_at=row.finished_at)


class ReplayRunList(Page[ReplayRunOut]):
    items: list[ReplayRunOut] = Field(description="newest first")
