"""Request and response models of the training API."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from server.db.models import TrainingRun
from server.schemas import UtcDatetime


class TrainRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    kind: str = Field("graspnet", min_length=1, max_length=32,
                      description="what to train (GET /api/training-kinds lists them): graspnet is "
                      "the Smart grasp controller's network")
    config: dict[str, Any] | None = Field(None, description="hyper-parameters and network sizes of the "
                                          "kind to override (graspnet's defaults: seed 001, section 5.3)")


class TrainingKindOut(BaseModel):
    name: str
    description: str
    config_schema: dict[str, Any] = Field(description="JSON schema of the kind's config, with its defaults")


class TrainingRunOut(BaseModel):
    id: int
    step_id: int
    kind: str
    status: str
    iteration: int
    total_iterations: int
    progress: float = Field(description="iteration / total_iterations")
    loss_curve: list[float | None]
    metrics: dict[str, Any] | None
    checkpoint_iteration: int | None
    config: dict[str, Any]
    worker_id: str | None
    heartbeat_at: UtcDatetime | None
    error: str | None
    created_at: UtcDatetime
    started_at: UtcDatetime | None
    finished_at: UtcDatetime | None

    @classmethod
    def from_row(cls, run: TrainingRun) -> "TrainingRunOut":
        return cls(id=run.id, step_id=run.step_id, kind=run.kind, status=run.status, iteration=run.iteration,
                   total_iterations=run.total_iterations,
                   progress=run.iteration / run.total_iterations if run.total_iterations else 0.0,
                   loss_curve=list(run.loss_curve or []), metrics=run.metrics,
                   checkpoint_iteration=run.checkpoint_iteration, config=run.config,
                   worker_id=run.worker_id, heartbeat_at=run.heartbeat_at, error=run.error,
                   created_at=run.created_at, started_at=run.started_at, finished_at=run.finished_at)


class TrainingRunList(BaseModel):
    items: list[TrainingRunOut]
    total: int


class GraspOut(BaseModel):
    row: int
    col: int
    q: float = Field(description="grasp quality of the cell, in [0, 1]")
    angle: float = Field(description="Phi, radians in [-pi/4, pi/4]: how far the object in the "
                         "window appears turned counter-clockwise on the image from the demonstration")
    x: float = Field(description="window centre in frame pixels (pixel centres at integers)")
    y: float


class HeatMapOut(BaseModel):
    step_id: int
    run_id: int = Field(description="the training run whose weights made the map")
    iteration: int = Field(description="the iteration of its checkpoint")
    source: Literal["live", "stored"]
    frame_id: int | None = Field(description="the stored frame it was computed on (null: live)")
    frame_width: int
    frame_height: int
    shape: tuple[int, int] = Field(description="(rows, cols) of the maps: 23 x 33 for 640x480")
    window: int = Field(description="pixels per side of the window each cell stands for")
    stride: int = Field(description="pixels between neighbouring cells; cell (r, c) is the window "
                        "centred at x = stride c + (window - 1) / 2, y = stride r + (window - 1) / 2")
    q_map: list[list[float]] = Field(description="grasp quality per cell, rows of cols")
    angle_map: list[list[float]] = Field(description="Phi per cell, radians")
    best: GraspOut = Field(description="the cell with the highest Q")
