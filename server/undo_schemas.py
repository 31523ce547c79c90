"""Response bodies of the undo endpoints (``/api/demonstrations/{id}/undo``)."""

from __future__ import annotations

from pydantic import BaseModel, Field

from server.db.models import StepEdit
from server.demonstration_schemas import DemonstrationOut
from server.schemas import UtcDatetime


class StepEditOut(BaseModel):
    id: int
    kind: str = Field(description="delete | rerecord | move | example")
    label: str = Field(description="what was done, e.g. 'delete step 3 (pick)'")
    created_at: UtcDatetime

    @classmethod
    def from_row(cls, edit: StepEdit) -> "StepEditOut":
        return cls(id=edit.id, kind=edit.kind, label=edit.label, created_at=edit.created_at)


class UndoHistoryOut(BaseModel):
    items: list[StepEditOut] = Field(description="the changes that can be undone, newest first")


class UndoneOut(BaseModel):
    undone: StepEditOut
    remaining: int = Field(description="changes that can still be undone")
    demonstration: DemonstrationOut = Field(description="the demonstration after the undo")
