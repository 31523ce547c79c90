"""What a pick step's network has learned: its heat map on a frame (with the weights of the
step's latest checkpoint, so a model can be looked at while it still trains), and a grid of the
samples it trains on (seed 001, Figure 4)."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query, Request, Response

from server.api.deps import ReadSessionDep, RobotServiceDep
from server.api.schemas.learning import GraspOut, HeatMapOut
from server.errors import NotFound
from server.services import frames, learning
from workers.graspnet import CROP, STRIDE, Grasp

router = APIRouter(prefix="/demonstrations/{demonstration_id}/steps/{step_id}", tags=["training"])
live_router = APIRouter(prefix="/smart-grasp", tags=["replays"])

PNG = {"content": {"image/png": {}}}
NOT_FOUND = {"description": "unknown demonstration, step or frame"}
NOT_PICK = {"description": "not a pick step, or an invalid parameter"}
DECIMALS = 4


@router.get("/heatmap", response_model=HeatMapOut, responses={
    200: {**PNG, "description": "the maps as JSON, or (format=png) the frame with the Q map over it"},
    404: NOT_FOUND, 409: {"description": "the step has no trained weights yet"}, 422: NOT_PICK})
def step_heat_map(
    demonstration_id: int, step_id: int, session: ReadSessionDep, robot: RobotServiceDep,
    request: Request,
    source: Annotated[Literal["live", "stored"] | None, Query(
        description="live: a fresh wrist-camera frame; stored: a stored frame (frame_id, by "
                    "default the step's hover frame). Default: live, or stored with frame_id")] = None,
    frame_id: Annotated[int | None, Query(description="a stored frame (see frame_id of steps "
                                                       "and examples)")] = None,
    format: Annotated[Literal["json", "png"], Query(description="json: the maps; png: an "
                                                               "overlay on the frame")] = "json",
) -> HeatMapOut | Response:
    """The grasp-quality (Q) and angle (Phi) maps of the step's latest weights on a frame, one
    cell per 128x128 window at a 16-pixel stride (23 x 33 for 640x480), and the best grasp.
    The PNG shows Q in jet colours (blue 0, red 1) and the best grasp's window turned by Phi."""
    source = source or ("stored" if frame_id is not None else "live")
    heat = learning.step_heat_map(session, request.app.state.grasp_models, demonstration_id, step_id,
                                  source, frame_id, live_frame=lambda: robot.camera.frame().rgb)
    if format == "png":
        png = frames.encode_png(learning.render_heat_map(heat.frame, heat.q_map, heat.grasp))
        return Response(png, media_type="image/png", headers={
            "Cache-Control": "no-store", "X-Training-Run": str(heat.run_id),
            "X-Checkpoint-Iteration": str(heat.iteration)})
    x, y = heat.grasp.pixel
    return HeatMapOut(
        step_id=heat.step_id, run_id=heat.run_id, iteration=heat.iteration, source=heat.source,
        frame_id=heat.frame_id, frame_width=heat.frame.shape[1], frame_height=heat.frame.shape[0],
        shape=heat.q_map.shape, window=CROP, stride=STRIDE,
        q_map=heat.q_map.round(DECIMALS).tolist(), angle_map=heat.angle_map.round(DECIMALS).tolist(),
        best=GraspOut(row=heat.grasp.row, col=heat.grasp.col, q=round(heat.grasp.q, DECIMALS),
                      angle=round(heat.grasp.angle, DECIMALS), x=x, y=y))


@router.get("/dataset-preview", response_class=Response, responses={
    200: {**PNG, "description": "n positives (green borders, yellow tick: the angle label) above "
                                "n negatives (red; orange: other demonstrations' objects)"},
    404: {"description": "unknown demonstration or step"},
    422: {"description": "not a pick step, no hover frame, or an invalid parameter"}})
def dataset_preview(
    demonstration_id: int, step_id: int, session: ReadSessionDep,
    n: Annotated[int, Query(ge=1, le=64, description="samples of each kind")] = 16,
    seed: Annotated[int, Query(ge=0, le=2**31 - 1, description="the same seed, the same samples")] = 0,
    columns: Annotated[int | None, Query(ge=1, le=16, description="tiles per row (default: "
                                                                   "n, at most 8)")] = None,
) -> Response:
    """Training samples generated from the step's data as a PNG grid, as the network sees them
    (random rotation, crops, colour jitter; default sample settings)."""
    grid = learning.dataset_preview(session, demonstration_id, step_id, n, seed, columns or min(n, 8))
    return Response(frames.encode_png(grid), media_type="image/png", headers={"Cache-Control": "no-store"})


def _live_view(request: Request):
    live = request.app.state.controllers.get("smart_grasp").live
    if live.rgb is None:
        raise NotFound("the Smart grasp controller has not run since the server started: replay a "
                       "pick step with it first")
    return live


@live_router.get("/live", responses={404: {"description": "no Smart grasp servo iteration yet"}})
def smart_grasp_live(request: Request) -> dict:
    """The Smart grasp controller's last servo iteration (seed 001, Figures 6 and 10): the step,
    the best window (Q, position in the frame, Phi), whether the mirrored frame was read, the
    commanded velocities (vx, vy in m/s in the end-effector frame, the turn in rad/s), and the
    Q map. The same goes out on /api/events as ``controller`` events of type ``smart_grasp``."""
    live = _live_view(request)
    return {"step_id": live.step_id, "at": live.at, **live.details,
            "shape": list(live.q_map.shape), "q_map": live.q_map.round(DECIMALS).tolist()}


@live_router.get("/live.png", response_class=Response, responses={
    200: {**PNG, "description": "the last servo frame with its Q map and best window"},
    404: {"description": "no Smart grasp servo iteration yet"}})
def smart_grasp_live_png(request: Request) -> Response:
    """The wrist frame of the last servo iteration with the heat map over it."""
    live = _live_view(request)
    reading = live.reading
    grasp = Grasp(reading.row, reading.col, reading.q, reading.phi)
    png = frames.encode_png(learning.render_heat_map(live.rgb, live.q_map, grasp))
    return Response(png, media_type="image/png", headers={"Cache-Control": "no-store"})
