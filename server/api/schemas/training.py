"""Request and response bodies of the training endpoints (:mod:`server.api.routes.training`)."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, Field

from server.api.schemas.common import Page, RequestModel, UtcDatetime
from server.db.models import TrainingRun


class TrainRequest(RequestModel):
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
    def from_row(cls, run: TrainingRun) -> TrainingRunOut:
        return cls(id=run.id, step_id=run.step_id, kind=run.kind, status=run.status, iteration=run.iteration,
                   total_iterations=run.total_iterations,
                   progress=run.iteration / run.total_iterations if run.total_iterations else 0.0,
                   loss_curve=list(run.loss_curve or []), metrics=run.metrics,
                   checkpoint_iteration=run.checkpoint_iteration, config=run.config,
                   worker_id=run.worker_id, heartbeat_at=run.heartbeat_at, error=run.error,
                   created_at=run.created_at, started_at=run.started_at, finished_at=run.finished_at)


class TrainingRunList(Page[TrainingRunOut]):
    pass
