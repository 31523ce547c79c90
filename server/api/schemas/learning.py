"""Response bodies of the learning endpoints (:mod:`server.api.routes.learning`): a pick step's
heat map and its best grasp."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field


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
