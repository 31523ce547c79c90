"""The 3D view (viser, :mod:`server.services.viewer`): whether it runs and on which port, and
which demonstration it shows (the page says which one it has open)."""

from __future__ import annotations

from fastapi import APIRouter, Request

from server.api.deps import ReadSessionDep
from server.api.schemas.viewer import ViewerDemonstrationIn, ViewerOut
from server.db.models import Demonstration
from server.errors import NotFound

router = APIRouter(prefix="/viewer", tags=["viewer"])

OFF = "the 3D view is turned off (COBOT_VISER_ENABLED=false)"


def _status(request: Request) -> ViewerOut:
    viewer = getattr(request.app.state, "viewer", None)
    if viewer is None:
        return ViewerOut(enabled=False, port=None, reason=OFF, hand_guiding=False,
                         demonstration_id=None, shown_demonstration_id=None)
    status = viewer.status
    return ViewerOut(enabled=status.enabled, port=status.port, reason=status.reason,
                     hand_guiding=status.enabled and status.hand_guiding,
                     demonstration_id=viewer.chosen_demonstration,
                     shown_demonstration_id=viewer.shown_demonstration if status.enabled else None)


@router.get("", response_model=ViewerOut)
def viewer_status(request: Request) -> ViewerOut:
    """Whether the 3D view runs, its port, and why not if it does not."""
    return _status(request)


@router.put("/demonstration", response_model=ViewerOut,
            responses={404: {"description": "no demonstration with this id"}})
def show_demonstration(body: ViewerDemonstrationIn, request: Request, session: ReadSessionDep) -> ViewerOut:
    """Show this demonstration's steps in the 3D view (the page calls it when it opens one)."""
    if body.demonstration_id is not None and session.get(Demonstration, body.demonstration_id) is None:
        raise NotFound(f"demonstration {body.demonstration_id} does not exist")
    viewer = getattr(request.app.state, "viewer", None)
    if viewer is not None:
        viewer.show_demonstration(body.demonstration_id)
    return _status(request)
