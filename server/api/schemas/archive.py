"""Response bodies of the demonstration archive endpoints (:mod:`server.api.routes.archive`):
export and import."""

from __future__ import annotations

from pydantic import BaseModel


class ImportedDemonstrationOut(BaseModel):
    """The demonstration an import created."""

    id: int
    name: str
    step_count: int
