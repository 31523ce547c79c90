"""Response bodies of the controller endpoints (:mod:`server.api.routes.controllers`)."""

from __future__ import annotations

from pydantic import BaseModel, Field

from server.core.vocabulary import Action


class ControllerOut(BaseModel):
    name: str = Field(description="what a step, a run or COBOT_DEFAULT_CONTROLLERS names it by")
    description: str
    actions: list[Action] = Field(description="the actions of the steps it runs")
    default_for: list[Action] = Field(description="the actions it runs unless the step or the run "
                                                  "names another controller (COBOT_DEFAULT_CONTROLLERS)")
