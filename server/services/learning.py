"""The learner as the server uses it: show what a step's network has learned: its heat map on
a frame, and samples of its training set (seed 001, Figure 4). Queueing training runs is
:mod:`server.services.training`.

Heat maps and previews are CPU work (tens to hundreds of milliseconds): call them from a thread
(FastAPI runs ``def`` endpoints in its threadpool), never on the event loop.

Usage::

    heat = step_heat_map(session, models, demo_id, step_id, "stored")
    png = frames.encode_png(render_heat_map(heat.frame, heat.q_map, heat.grasp))
"""

from __future__ import annotations

import logging
import math
import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from sqlalchemy.orm import Session

from server.controllers import GraspModel
from server.db.models import Step
from server.errors import Conflict, InvalidRequest, NotFound, check_id
from server.services import demonstrations as store
from server.services import frames
from server.services import training_runs as runs
from server.services.training_kinds import check_trainable, load_training_data
from workers.dataset import SampleGenerator, object_symmetry, preview_grid
from workers.graspnet import (
    CROP,
    Grasp,
    GraspNet,
    best_grasp,
    cell_to_pixel,
    heat_map,
    model_from_bytes,
    prepare_for_inference,
)

log = logging.getLogger(__name__)

HeatMapSource = Literal["live", "stored"]


# -- models loaded from stored weights ----------------------------------------------------------


@dataclass(frozen=True)
class LoadedModel:
    run_id: int
    iteration: int
    """The checkpoint's iteration (a run still training writes a newer one now and then)."""
    model: GraspNet
    symmetry: int = 1
    """The object's rotational symmetry the model was trained for (0: round, no orientation)."""
    background_q: float | None = None
    """The highest Q the model gives the demonstration's hover frame away from the object: what
    it says of a scene without the object, the floor its threshold is set above."""

    def for_controller(self) -> GraspModel:
        return GraspModel(self.model, self.run_id, self.iteration, self.symmetry, self.background_q)


BACKGROUND_MIN_OFFSET_PX = 48.0
"""Cells whose window centre is farther than this from the hover frame's centre (along x or y)
are background: beyond where training's positives (4 px shift) and their overlap reach."""


def calibrate(model: GraspNet, hover: np.ndarray, configured_symmetry) -> tuple[int, float]:
    """``(symmetry, background_q)`` of a model on its demonstration's hover frame: the symmetry
    configured for its training, or measured as training measured it (auto); the highest Q away
    from the object."""
    symmetry = object_symmetry(hover) if configured_symmetry in (None, "auto") else int(configured_symmetry)
    q_map, _ = heat_map(model, hover)
    rows, cols = np.mgrid[:q_map.shape[0], :q_map.shape[1]]
    x, y = cell_to_pixel(rows, cols)
    height, width = hover.shape[:2]
    away = np.maximum(np.abs(x - (width - 1) / 2), np.abs(y - (height - 1) / 2)) > BACKGROUND_MIN_OFFSET_PX
    return symmetry, float(q_map[away].max()) if away.any() else 0.0


class GraspModels:
    """The last few GraspNets deserialised from stored weights, keyed by (step, run, checkpoint
    iteration): repeated heat maps of a step cost one small query, not a ``torch.load``. A run
    that writes a newer checkpoint is loaded again. Safe to share between threads (inference
    does not change a model)."""

    def __init__(self, size: int = 8) -> None:
        self.size = size
        self.loads = 0
        """How many models were deserialised (for tests and curious operators)."""
        self._models: OrderedDict[tuple[int, int, int], LoadedModel] = OrderedDict()
        self._lock = threading.Lock()

    def latest(self, session: Session, step_id: int) -> LoadedModel | None:
        """The model of the step's latest checkpoint
        (:func:`~server.services.training_runs.latest_weights`), or ``None`` if it has none. Call
        inside a transaction of ``session``."""
        reference = runs.latest_checkpoint(session, step_id)
        if reference is None:
            return None
        run_id, iteration = reference
        cached = self._get((step_id, run_id, iteration))
        if cached is not None:
            return cached
        stored = runs.run_checkpoint(session, run_id)
        if stored is None:  # the run was deleted meanwhile
            return None
        iteration, weights = stored
        model = prepare_for_inference(model_from_bytes(weights))
        loaded = LoadedModel(run_id, iteration, model, *self._calibration(session, step_id, run_id, model))
        with self._lock:
            self.loads += 1
            self._models[(step_id, run_id, iteration)] = loaded
            while len(self._models) > self.size:
                self._models.popitem(last=False)
        return loaded

    @staticmethod
    def _calibration(session: Session, step_id: int, run_id: int, model: GraspNet) -> tuple:
        """``(symmetry, background_q)`` on the step's hover frame, or ``()`` (the defaults) when
        the step has none any more."""
        step = session.get(Step, step_id)
        try:
            hover = check_trainable(session, step) if step is not None else None
        except InvalidRequest:
            hover = None
        if hover is None:
            return ()
        config = runs.get_run(session, run_id).config or {}
        return calibrate(model, frames.decode_png(hover.frame.png), config.get("samples", {}).get("symmetry"))

    def _get(self, key: tuple[int, int, int]) -> LoadedModel | None:
        with self._lock:
            loaded = self._models.get(key)
            if loaded is not None:
                self._models.move_to_end(key)
            return loaded


# -- heat maps ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class StepHeatMap:
    step_id: int
    run_id: int
    iteration: int
    source: HeatMapSource
    frame_id: int | None
    """The stored frame it was computed on; ``None`` for a live frame."""
    frame: np.ndarray
    q_map: np.ndarray
    angle_map: np.ndarray
    grasp: Grasp


def pick_step(session: Session, demonstration_id: int, step_id: int) -> Step:
    """The step, :class:`NotFound` if it is not in the demonstration, :class:`InvalidRequest`
    unless it is a pick step (only pick steps have a grasp network)."""
    step, _ = store.get_step(session, demonstration_id, step_id)
    if step.action != "pick":
        raise InvalidRequest(f"step {step_id} is a {step.action!r} step: only pick steps have a "
                             "grasp network (heat maps and training samples belong to pick steps)")
    return step


def step_heat_map(session: Session, models: GraspModels, demonstration_id: int, step_id: int,
                  source: HeatMapSource, frame_id: int | None = None,
                  live_frame: Callable[[], np.ndarray] | None = None) -> StepHeatMap:
    """The heat map of a pick step's latest weights on a frame: the wrist camera's now
    (``live``: ``live_frame()`` gives it), or a stored one (``stored``: frame ``frame_id``, by
    default the hover frame the step was trained on). :class:`NotFound` for unknown ids,
    :class:`Conflict` if the step has no weights yet, :class:`InvalidRequest` for a non-pick
    step or a frame the network cannot read."""
    if source == "live" and frame_id is not None:
        raise InvalidRequest("frame_id picks a stored frame: use source=stored with it, or leave "
                             "it out for the live wrist camera")
    if source == "live" and live_frame is None:
        raise InvalidRequest("no live camera here: use source=stored")
    step = pick_step(session, demonstration_id, step_id)
    png = None
    with session.begin():
        if source == "stored":
            frame_id, png = _stored_frame(session, step, frame_id)
        loaded = models.latest(session, step.id)
    if loaded is None:
        raise Conflict(f"pick step {step_id} has no trained weights yet: train the step first "
                       f"(POST /api/demonstrations/{demonstration_id}/steps/{step_id}/train) and "
                       "ask again once its first checkpoint is written")
    rgb = frames.decode_png(png) if png is not None else live_frame()
    if rgb.shape[0] < CROP or rgb.shape[1] < CROP:
        raise InvalidRequest(f"the frame is {rgb.shape[1]}x{rgb.shape[0]} pixels: the network "
                             f"needs at least {CROP}x{CROP}")
    q_map, angle_map = heat_map(loaded.model, rgb)
    return StepHeatMap(step.id, loaded.run_id, loaded.iteration, source, frame_id, rgb, q_map,
                       angle_map, best_grasp(q_map, angle_map))


def _stored_frame(session: Session, step: Step, frame_id: int | None) -> tuple[int, bytes]:
    if frame_id is None:
        try:
            frame_id = check_trainable(session, step).frame_id
        except InvalidRequest as exc:
            raise InvalidRequest(f"{exc}; or give frame_id= of another stored frame") from None
    check_id(frame_id, "frame")
    stored = frames.frame_png(session, frame_id)
    if stored is None:
        raise NotFound(f"frame {frame_id} does not exist")
    return frame_id, stored[1]


OVERLAY_ALPHA = (0.25, 0.7)
"""Opacity of the Q map where Q is 0 and where it is 1: the scene shows through the low cells."""
MARKER_COLOUR = (255, 255, 255)


def render_heat_map(rgb: np.ndarray, q_map: np.ndarray, grasp: Grasp) -> np.ndarray:
    """``rgb`` with the Q map over it and the best grasp marked.

    Q is drawn in jet colours (blue 0 to red 1, more opaque where it is higher), each cell's
    value at its window's centre (:func:`~workers.graspnet.cell_to_pixel`) and interpolated in
    between; the border strip that no window is centred on is left as it is. The best grasp is
    its 128x128 window turned by its angle Phi (counter-clockwise on the image, as in
    :mod:`workers.graspnet`), a tick through it along Phi and a dot at its centre."""
    height, width = rgb.shape[:2]
    x0, y0 = cell_to_pixel(0, 0)
    x1, y1 = cell_to_pixel(1, 1)
    # map cell (r, c) -> frame pixel (x0 + c * stride, y0 + r * stride), pixel centres at integers
    to_frame = np.array([[x1 - x0, 0.0, x0], [0.0, y1 - y0, y0]])
    q = cv2.warpAffine(np.asarray(q_map, np.float32), to_frame, (width, height), flags=cv2.INTER_LINEAR,
                       borderMode=cv2.BORDER_REPLICATE)
    covered = cv2.warpAffine(np.ones_like(q_map, np.float32), to_frame, (width, height),
                             flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
    colours = cv2.cvtColor(cv2.applyColorMap(np.clip(q * 255, 0, 255).astype(np.uint8), cv2.COLORMAP_JET),
                           cv2.COLOR_BGR2RGB)
    low, high = OVERLAY_ALPHA
    alpha = ((low + (high - low) * np.clip(q, 0, 1)) * (covered > 0.999))[..., None]
    out = (rgb.astype(np.float32) * (1 - alpha) + colours.astype(np.float32) * alpha).round().astype(np.uint8)

    cx, cy = grasp.pixel
    along = np.array([math.cos(grasp.angle), -math.sin(grasp.angle)])  # y grows downwards
    across = np.array([-along[1], along[0]])
    half = CROP / 2
    corners = [np.array([cx, cy]) + half * (sa * along + sb * across)
               for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    cv2.polylines(out, [np.round(corners).astype(np.int32)], True, MARKER_COLOUR, 2, cv2.LINE_AA)
    tick_start, tick_end = (np.array([cx, cy]) + s * 0.6 * half * along for s in (-1, 1))
    cv2.line(out, tuple(np.round(tick_start).astype(int)), tuple(np.round(tick_end).astype(int)),
             MARKER_COLOUR, 2, cv2.LINE_AA)
    cv2.circle(out, (round(cx), round(cy)), 5, MARKER_COLOUR, -1, cv2.LINE_AA)
    return out


# -- the training set, as the network sees it ---------------------------------------------------


def dataset_preview(session: Session, demonstration_id: int, step_id: int, n: int, seed: int,
                    columns: int) -> np.ndarray:
    """An RGB image of ``n`` positive samples above ``n`` negatives generated from the step's
    training data (hover frame, examples, other demonstrations' hover frames), with the default
    sample settings: :func:`workers.dataset.preview_grid`."""
    step = pick_step(session, demonstration_id, step_id)
    with session.begin():
        data = load_training_data(session, step)
    try:
        generator = SampleGenerator(data.hover_frames, data.negative_frames)
    except ValueError as exc:  # e.g. a frame too small to crop negatives from
        raise InvalidRequest(f"cannot generate samples from step {step_id}'s frames: {exc}") from None
    return preview_grid(generator, n=n, seed=seed, columns=columns)
