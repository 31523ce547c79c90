"""Response body of ``GET /api/health`` (:mod:`server.api.routes.health`)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field


class HealthOut(BaseModel):
    status: Literal["ok", "degraded"]
    robot_connected: bool
    sim_time: float | None
    renderer: str | None = Field(None, description="camera renderer in use (null until first frame)")
    realtime: bool | None = None
