"""Request and response bodies of the 3D view's endpoints (:mod:`server.api.routes.viewer`)."""

from __future__ import annotations

from pydantic import BaseModel, Field

from server.api.schemas.common import RequestModel
from server.errors import MAX_ID


class ViewerOut(BaseModel):
    enabled: bool = Field(description="whether the 3D view runs")
    port: int | None = Field(description="its port on the server's host (open http://<host>:<port>/); "
                                         "null while off")
    reason: str | None = Field(description="why it is off (null while it runs)")
    hand_guiding: bool = Field(description="whether dragging its gizmo moves the robot (off while the "
                                           "API has a token: the 3D view cannot check it)")
    demonstration_id: int | None = Field(description="the demonstration asked for (null: the one "
                                                     "edited last is shown)")
    shown_demonstration_id: int | None = Field(description="the demonstration whose steps it shows")


class ViewerDemonstrationIn(RequestModel):
    demonstration_id: int | None = Field(None, ge=1, le=MAX_ID,
                                         description="the demonstration to show; null: the one edited last")
