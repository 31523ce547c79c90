"""The controllers a step can replay on: their names, what each does, the actions it runs and
the actions it runs by default (the page's controller choice reads this)."""

from __future__ import annotations

from fastapi import APIRouter, Request

from server.api.deps import ReplayServiceDep
from server.api.schemas.controllers import ControllerOut
from server.core.vocabulary import ACTIONS, CONTROLLER_ACTIONS, CONTROLLER_NAMES

router = APIRouter(prefix="/controllers", tags=["replay"])


@router.get("", response_model=list[ControllerOut])
def list_controllers(request: Request, service: ReplayServiceDep) -> list[ControllerOut]:
    """Every controller of this server, in the order the page offers them."""
    descriptions = request.app.state.controllers.describe()
    defaults = service.engine.defaults
    order = {name: i for i, name in enumerate(CONTROLLER_NAMES)}
    return [ControllerOut(name=name, description=description,
                          actions=list(CONTROLLER_ACTIONS.get(name, ACTIONS)),
                          default_for=[action for action in ACTIONS if defaults.get(action) == name])
            for name, description in sorted(descriptions.items(),
                                             key=lambda item: (order.get(item[0], len(order)), item[0]))]


@router.get("/defaults", response_model=dict[str, str])
def default_controllers(service: ReplayServiceDep) -> dict[str, str]:
    """The controller each action uses when neither the run nor the step overrides it
    (``COBOT_DEFAULT_CONTROLLERS``)."""
    return service.engine.defaults
