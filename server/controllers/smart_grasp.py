"""The Smart grasp controller (seed 001, section 4.3): find the object wherever it lies and grasp
it as demonstrated.

A pick step's demonstration is the hover pose ``p_hover`` (the step before the pick, whose wrist
frame the step's GraspNet learned from, with the object at the image centre) and the grasp pose
``p_target``. At replay, starting at ``p_hover``, the controller servos: take a wrist frame, run the
network on the full frame, find the maximum of Q, and drive the end effector toward it (XY
velocity in proportion to the maximum's distance from the image centre, with a Bézier-shaped speed
profile that saturates smoothly) while turning it about the approach axis by the angle ``Phi``
the network reads there; until both velocities fall below their thresholds (or a timeout, a
failure). Then it performs the demonstrated relative motion ``p_hover -> p_target`` in the end
effector frame, closes the gripper and reports whether the object is held.

No camera intrinsics and no hand-eye calibration: only the fixed mapping of image axes to end
effector axes of the wrist camera's mount (:class:`sim_backend.camera.WristCameraSpec`): image
right = EE +y, image down = EE -x, and turning the end effector by ``+a`` about its approach axis
turns the image content counter-clockwise on screen by ``a``.

Rotation within the wrist's limits. Objects may lie turned by up to +-160 deg, but the network
reads angles only within +-45 deg (its labels are clamped there), and the last joint turns +-166
deg in all, so from a demonstration with the wrist far from the middle of its range the robot
cannot always turn the short way round. The controller therefore first measures how far the
object lies turned, all the way round, by turning the object's window in software and reading it
again (:func:`turn_candidates`), and plans the turn the wrist has room for (:func:`plan_turn`):
the short way, the long way, or, as section 6 suggests, half a turn less with the object then seen
*mirrored* (turned by 180 deg): a parallel gripper grasps an object turned by ``t`` the same as
one turned by ``t - 180 deg`` (right for grasps at the object's centre). Near the planned turn it
aligns on the mean of nine such readings, steadier than one.

The controller uses the latest model of the step (a checkpoint of a run still training will do:
section 3.5). A pick step without a model falls back to another controller (Cartesian by
default) and the result says so.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable, NamedTuple, Sequence

import numpy as np
import torch

from sim_backend.robot import MotionRefused, MotionStatus, Pose, RobotError

from server.controllers.base import Controller, Outcome, StepContext, StepResult
from server.controllers.motion import CartesianController, error_outcome, finish_step
from server.controllers.depth import approach_clearance, project
from workers.dataset import rotated_windows
from workers.graspnet import CROP, PHI_LIMIT, GraspNet, cell_to_pixel, decode_angle, frame_to_tensor

log = logging.getLogger(__name__)

TRACK_RADIUS_PX = 64.0
"""Once the servo has found the object, it follows the best window within this many pixels of
where it saw the object last (the object moves less than that between two frames), so another
object in view cannot take over."""
WRIST_JOINT = 6
WRIST_LIMIT = 2.8973
"""Franka's joint 7 limit, rad (either way)."""


@dataclass(frozen=True)
class ServoConfig:
    period_s: float = 0.1
    """Robot time per control iteration: a frame, the network, a velocity command."""
    max_linear_speed: float = 0.2
    """m/s, reached at ``saturation_px`` from the image centre."""
    saturation_px: float = 150.0
    max_angular_speed: float = 1.4
    """rad/s, reached at ``|Phi| = 45 deg``."""
    position_tolerance_px: float = 4.0
    angle_tolerance_rad: float = 0.06
    """Servoing ends when the object is this close to the image centre and to the demonstrated
    orientation (both speeds below the ones these errors command)."""
    min_quality: float = 0.3
    """A frame whose best Q is below this does not show the object."""
    timeout_s: float = 8.0
    """Robot time after which the search is given up (the step fails)."""
    choose_within_px: float = 40.0
    """The turn is planned when the object is first seen, and again when it first comes this close
    to the image centre, where the view of it is best."""
    wrist_margin: float = 0.15
    """rad the planned turn keeps from the wrist's limit."""
    bezier: tuple[float, float] = (0.6, 1.0)
    """Inner control values of the cubic Bézier speed profile from (0, 0) to (1, 1)."""
    max_palm_rise_m: float = 0.033
    """Before the approach: something under the hand rising more than this above the point the
    fingertips will reach would take the palm (the Panda's is about 3.7 cm above it)
    (:mod:`server.controllers.depth`): it is not the demonstrated object, and the search goes on."""
    max_finger_rise_m: float = 0.012
    """The same where the open fingers come down: they must reach down beside the object."""
    max_targets: int = 3
    """Places the servo may converge on before the step fails (each refused one is avoided)."""
    avoid_radius_px: float = 48.0
    """A heat-map peak this close to a refused place (projected into the frame) is not chosen."""


def bezier_speed(u: float, controls: tuple[float, float] = (0.6, 1.0)) -> float:
    """Speed profile in [0, 1] for a normalised error ``u`` (clipped to [0, 1]): the cubic Bézier
    with control values 0, a, b, 1; with the defaults it starts at slope 1.8 (brisk near the
    target) and flattens to slope 0 at saturation (no jerk when the error crosses it)."""
    u = min(max(u, 0.0), 1.0)
    a, b = controls
    return 3 * u * (1 - u) ** 2 * a + 3 * u * u * (1 - u) * b + u ** 3


class Reading(NamedTuple):
    """Where the network sees the object in a frame."""

    x: float
    """Image position of the best window's centre, px (sub-cell)."""
    y: float
    q: float
    phi: float
    """Angle by which the object appears turned, rad, in [-pi/4, pi/4] (of the reading used)."""
    row: int
    col: int


def _plateau_centre(q_map: np.ndarray, row: int, col: int, radius: int = 2) -> tuple[float, float]:
    """Sub-cell position (row, col) of the maximum at ``(row, col)``: the centroid of the cells
    around it by how far their Q rises above half the maximum, taken again around the first
    centroid (the arg-max may sit at the plateau's edge). A trained map is often saturated (Q = 1.0)
    over a few neighbouring cells, where a parabola through the maximum says nothing and the
    arg-max jumps between them from frame to frame; the plateau's centroid stays put."""
    floor = 0.5 * q_map[row, col]
    centre = (float(row), float(col))
    for _ in range(2):
        r, c = int(round(centre[0])), int(round(centre[1]))
        r0, c0 = max(r - radius, 0), max(c - radius, 0)
        patch = q_map[r0:r + radius + 1, c0:c + radius + 1]
        weights = np.clip(patch - floor, 0.0, None)
        total = float(weights.sum())
        if total <= 0.0:
            break
        rows, cols = np.mgrid[r0:r0 + patch.shape[0], c0:c0 + patch.shape[1]]
        centre = float((weights * rows).sum() / total), float((weights * cols).sum() / total)
    return centre


def read_frame(model: GraspNet, rgb: np.ndarray, near: tuple[float, float] | None = None,
               radius_px: float = TRACK_RADIUS_PX) -> tuple[Reading, np.ndarray, np.ndarray]:
    """Run the network on a frame; returns the reading and the (q, angle) maps. With ``near``
    (x, y), the best window within ``radius_px`` of it: the object being servoed on, not another
    one elsewhere in view."""
    x = frame_to_tensor(rgb)
    if model.features[0].weight.is_contiguous(memory_format=torch.channels_last):
        x = x.contiguous(memory_format=torch.channels_last)
    with torch.inference_mode():
        out = model(x)[0]
    q_map = out[0].numpy()
    angle_map = decode_angle(out[1], out[2]).numpy()
    search = q_map
    if near is not None:
        rows, cols = np.mgrid[:q_map.shape[0], :q_map.shape[1]]
        cx, cy = cell_to_pixel(rows, cols)
        inside = np.maximum(np.abs(cx - near[0]), np.abs(cy - near[1])) <= radius_px
        if inside.any():
            search = np.where(inside, q_map, -np.inf)
    row, col = np.unravel_index(int(np.argmax(search)), q_map.shape)
    px, py = cell_to_pixel(*_plateau_centre(q_map, row, col))
    return Reading(px, py, float(q_map[row, col]), float(angle_map[row, col]), int(row), int(col)), q_map, angle_map


TURN_SEARCH_STEPS = 36
"""Turns of the object's window tried to find how far the object lies turned (every 10 deg)."""
FINE_TURN_RAD = math.radians(20)
"""Closer than this to the planned turn, the servo turns by the network's reading at the object."""


def turned_about_approach(reference: Sequence[float], now: Sequence[float]) -> float:
    """How far the end effector at orientation ``now`` is turned about its approach (z) axis from
    ``reference``, rad in (-pi, pi] (right-handed about the approach axis)."""
    x_ref, x_now = rotate_vector(reference, (1.0, 0.0, 0.0)), rotate_vector(now, (1.0, 0.0, 0.0))
    z_now = rotate_vector(now, (0.0, 0.0, 1.0))
    return math.atan2(float(np.dot(np.cross(x_ref, x_now), z_now)), float(np.dot(x_ref, x_now)))


def wrap_angle(angle: float) -> float:
    return math.remainder(angle, 2 * math.pi)


def turn_estimates(model: GraspNet, rgb: np.ndarray, x: float, y: float, betas: torch.Tensor,
                   min_quality: float = 0.3) -> list[float]:
    """The turns (rad) the object whose window is centred at ``(x, y)`` needs, one from each turn
    ``beta`` of the window for which the network's reading is within range (see
    :func:`turn_candidates`)."""
    reach = math.ceil(CROP / math.sqrt(2)) + 2  # a turned window's corners reach this far
    height, width = rgb.shape[:2]
    left, top = max(int(x) - reach, 0), max(int(y) - reach, 0)
    local = rgb[top:min(int(y) + reach + 1, height), left:min(int(x) + reach + 1, width)]
    centre = torch.tensor([[x - left, y - top]], dtype=torch.float32).expand(len(betas), 2)
    windows = rotated_windows(frame_to_tensor(local), centre, betas)
    if model.features[0].weight.is_contiguous(memory_format=torch.channels_last):
        windows = windows.contiguous(memory_format=torch.channels_last)
    with torch.inference_mode():
        out = model(windows)[:, :, 0, 0]
    phi = decode_angle(out[:, 1], out[:, 2])
    usable = (phi.abs() < PHI_LIMIT - 0.1) & (out[:, 0] >= min_quality)
    return [wrap_angle(float(b - f)) for b, f, ok in zip(betas, phi, usable) if ok]


def turn_candidates(model: GraspNet, rgb: np.ndarray, x: float, y: float, min_quality: float = 0.3,
                    steps: int = TURN_SEARCH_STEPS) -> list[float]:
    """End-effector turns about the approach axis (rad, in (-pi, pi]) that would bring the object
    whose window is centred at ``(x, y)`` to its demonstrated orientation, most certain first.

    The network reads angles only within +-45 deg (beyond, its reading saturates, and half a turn
    from the demonstration it is ambiguous), so the window is turned in software by ``beta`` all
    the way round, as the training samples were: turned by ``beta``, an object turned by ``a``
    reads ``a + beta`` wherever that is within range, and every such reading says the object needs
    the turn ``beta - reading = -a``. Those estimates agree in clusters: one for an object without
    symmetry, two or four for a model trained for a symmetric one; each cluster's mean is a
    candidate (readings where the reading falls, at the ambiguous half turn, scatter and form
    none)."""
    betas = torch.arange(steps, dtype=torch.float32) * (2 * math.pi / steps) - math.pi
    clusters = cluster_turns(turn_estimates(model, rgb, x, y, betas, min_quality))
    return [_circular_mean(c) for c in clusters if len(c) >= 3]


def _near_any(point: tuple[float, float], others: Sequence[tuple[float, float]], radius: float) -> bool:
    return any(math.hypot(point[0] - x, point[1] - y) < radius for x, y in others)


def find_object(model: GraspNet, rgb: np.ndarray, q_map: np.ndarray, min_quality: float = 0.3,
                max_peaks: int = 4, avoid: Sequence[tuple[float, float]] = (),
                avoid_radius: float = 48.0) -> tuple[float, float, list[float]] | None:
    """Where the demonstrated object is in a frame that may show others like it: of the heat
    map's peaks (cells at least as high as their eight neighbours, Q >= ``min_quality``, highest
    first), the one whose window, turned all the way round, reads a consistent turn
    (:func:`turn_candidates`; a look-alike's readings scatter), else the highest. Peaks within
    ``avoid_radius`` px of a point of ``avoid`` (places already refused) are passed over. Returns
    its position (x, y) and turn candidates, or ``None`` if nothing else in view scores
    ``min_quality``."""
    padded = np.pad(q_map, 1, constant_values=-np.inf)
    neighbours = np.stack([padded[1 + dr:padded.shape[0] - 1 + dr, 1 + dc:padded.shape[1] - 1 + dc]
                           for dr in (-1, 0, 1) for dc in (-1, 0, 1) if dr or dc])
    peaks = np.argwhere((q_map >= neighbours.max(0)) & (q_map >= min_quality))
    if not len(peaks):
        return None
    peaks = [(row, col) for row, col in peaks.tolist()
             if not _near_any(cell_to_pixel(row, col), avoid, avoid_radius)]
    if not peaks:
        return None
    peaks = sorted(peaks, key=lambda rc: -q_map[rc[0], rc[1]])[:max_peaks]
    found = []
    for row, col in peaks:
        x, y = cell_to_pixel(*_plateau_centre(q_map, row, col))
        candidates = turn_candidates(model, rgb, x, y, min_quality)
        found.append((bool(candidates), x, y, candidates))
        if candidates and q_map[row, col] >= q_map[peaks[0][0], peaks[0][1]] - 1e-3:
            break  # the highest peak reads consistently: no need to look further
    consistent = [f for f in found if f[0]]
    _, x, y, candidates = (consistent or found)[0]
    return x, y, candidates


def fine_turn(model: GraspNet, rgb: np.ndarray, x: float, y: float, expected: float,
              min_quality: float = 0.3) -> float | None:
    """The turn the object needs, measured near the ``expected`` one (rad): the mean of the
    estimates from nine turns of the window within 40 deg of it, a steadier figure than one
    reading of the network; ``None`` if no estimate is within range."""
    betas = expected + torch.linspace(-math.radians(40), math.radians(40), 9)
    estimates = turn_estimates(model, rgb, x, y, betas, min_quality)
    near = [e for e in estimates if abs(wrap_angle(e - expected)) < PHI_LIMIT + 0.2]
    return _circular_mean(near) if near else None


def cluster_turns(estimates: Sequence[float], tolerance: float = 0.25) -> list[list[float]]:
    """Estimates grouped where they agree within ``tolerance`` (rad, circularly), largest first."""
    clusters: list[list[float]] = []
    for estimate in sorted(estimates):
        for cluster in clusters:
            if abs(wrap_angle(estimate - _circular_mean(cluster))) < tolerance:
                cluster.append(estimate)
                break
        else:
            clusters.append([estimate])
    # the first and last of the sorted estimates may belong together across +-pi
    if len(clusters) > 1 and abs(wrap_angle(_circular_mean(clusters[0]) - _circular_mean(clusters[-1]))) < tolerance:
        clusters[0] += clusters.pop()
    return sorted(clusters, key=len, reverse=True)


def _circular_mean(angles: Sequence[float]) -> float:
    return math.atan2(sum(math.sin(a) for a in angles), sum(math.cos(a) for a in angles))


class TurnPlan(NamedTuple):
    """How the servo turns the end effector: by ``turn`` from the orientation it started servoing
    in, then on the network's reading of the plain or ``mirrored`` frame."""

    turn: float
    mirrored: bool


def plan_turn(candidates: Sequence[float], wrist: float, turned: float, margin: float,
              mirror_penalty: float = 0.5) -> TurnPlan | None:
    """The turn to make among the candidates (turns from the current orientation), each also the
    full turn the other way round, and each plus half a turn on the mirrored reading (a parallel
    gripper grasps an object turned by ``t`` as one turned by ``t - 180 deg``, which the mirrored
    frame shows as demonstrated): the smallest the wrist (joint 7 at ``wrist``, turning with the
    end effector) has room for, a mirrored one only if it saves more than ``mirror_penalty``.
    ``turned``: how far the end effector has turned since the servo began (the plan's origin)."""
    options = []
    for candidate in candidates:
        for extra, mirrored in ((0.0, False), (math.pi, True)):
            base = wrap_angle(candidate + extra)
            for turn in (base, base - 2 * math.pi, base + 2 * math.pi):
                if abs(wrist + turn) <= WRIST_LIMIT - margin:
                    options.append((abs(turn) + (mirror_penalty if mirrored else 0.0), turn, mirrored))
    if not options:
        return None
    _, turn, mirrored = min(options)
    return TurnPlan(turned + turn, mirrored)


class GraspModel(NamedTuple):
    model: GraspNet
    run_id: int
    iteration: int


ModelSource = Callable[[int], "GraspModel | None"]
"""``step_id -> latest model of the step`` (``None`` if it has none yet)."""


@dataclass
class LiveView:
    """The last servo iteration, for the heat-map overlay over HTTP (the paper's Figures 6, 10)."""

    rgb: np.ndarray | None = None
    q_map: np.ndarray | None = None
    angle_map: np.ndarray | None = None
    reading: Reading | None = None
    mirrored: bool = False
    step_id: int | None = None
    at: float = 0.0
    details: dict = field(default_factory=dict)


def _quat_mul(a, b) -> np.ndarray:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def _quat_conj(q) -> np.ndarray:
    return np.array([-q[0], -q[1], -q[2], q[3]])


def rotate_vector(q, v) -> np.ndarray:
    return _quat_mul(_quat_mul(q, [*v, 0.0]), _quat_conj(q))[:3]


def relative_target(hover: Pose, target: Pose, now: Pose) -> Pose:
    """The demonstrated motion ``hover -> target``, expressed in the hover pose's end-effector
    frame, applied to the end effector at ``now``."""
    q_hover, q_now = np.asarray(hover.orientation), np.asarray(now.orientation)
    offset = rotate_vector(_quat_conj(q_hover), np.subtract(target.position, hover.position))
    turn = _quat_mul(_quat_conj(q_hover), np.asarray(target.orientation))
    position = np.asarray(now.position) + rotate_vector(q_now, offset)
    orientation = _quat_mul(q_now, turn)
    orientation /= np.linalg.norm(orientation)
    return Pose(tuple(float(v) for v in position), tuple(float(v) for v in orientation))


class SmartGraspController(Controller):
    name = "smart_grasp"
    description = ("closed-loop grasp with the step's GraspNet: servos over the object seen in the "
                   "wrist camera, then repeats the demonstrated approach and grasps; falls back to "
                   "Cartesian for a pick step without a trained model")

    def __init__(self, models: ModelSource, config: ServoConfig | None = None,
                 fallback: Controller | None = None) -> None:
        self.models = models
        self.config = config or ServoConfig()
        self.fallback = fallback or CartesianController()
        self.live = LiveView()

    # -- the step ------------------------------------------------------------------------

    def execute(self, context: StepContext) -> StepResult:
        step, robot = context.step, context.robot
        if step.action != "pick":
            return StepResult(Outcome.REFUSED, self.name, 0.0,
                              error=f"smart_grasp runs pick steps only, this is a {step.action!r} step")
        hover = context.previous
        model = self.models(step.step_id) if step.step_id is not None else None
        if model is None or hover is None:
            why = (f"pick step {step.index + 1} has no trained model yet" if hover is not None
                   else "the pick step has no hover step before it")
            result = self.fallback.execute(context)
            return StepResult(result.outcome, result.controller, result.duration, result.holding_object,
                              result.error, {**result.details, "fallback_from": self.name, "fallback_reason": why})
        try:
            return self._grasp(context, model, hover.pose)
        except MotionRefused as exc:
            robot.stop()
            return StepResult(Outcome.REFUSED, self.name, 0.0, error=str(exc))
        except RobotError as exc:
            robot.stop()
            return StepResult(error_outcome(context, exc), self.name, 0.0, error=str(exc))

    def _grasp(self, context: StepContext, model: GraspModel, hover: Pose) -> StepResult:
        robot, step = context.robot, context.step
        started = robot.get_state().time
        state = robot.get_state()
        if np.linalg.norm(np.subtract(state.ee_pose.position, hover.position)) > 0.01:
            context.emit({"type": "phase", "phase": "moving to the hover pose"})
            moved = robot.move_to_pose(hover, context.speed)  # e.g. a pick step replayed on its own
            if not moved.completed:
                return finish_step(context, self.name, moved)
        details: dict = {"model": {"run_id": model.run_id, "iteration": model.iteration}}
        avoid: list[np.ndarray] = []  # places converged on and refused, base frame
        for _ in range(self.config.max_targets):
            search = self.servo(context, model, avoid)
            details["servo"] = search
            if search["status"] != "converged":
                robot.stop()
                outcome = Outcome.CANCELLED if search["status"] == "cancelled" else Outcome.FAILED
                return StepResult(outcome, self.name, robot.get_state().time - started,
                                  error=search.get("error"), details=details)
            now = robot.get_state().ee_pose
            target = relative_target(hover, step.pose, now)
            context.emit({"type": "phase", "phase": "checking the space under the hand"})
            clearance = self._clearance(context, now, target)
            details["clearance"] = clearance
            if clearance is None or not clearance["blocked"]:
                break
            details.setdefault("refused_places", []).append(clearance)
            avoid.append(np.asarray(target.position, float))
            back = robot.move_to_pose(hover, context.speed)  # and look again from where the demonstration did
            if not back.completed:
                return finish_step(context, self.name, back)
        else:
            return StepResult(Outcome.FAILED, self.name, robot.get_state().time - started,
                              error=f"every place the servo found ({len(avoid)}) stands too tall for the "
                                    "demonstrated grasp: the palm would land on it", details=details)
        # the phases go out as controller events, for the operator's program pointer
        context.emit({"type": "phase", "phase": "coming down to the grasp and closing the gripper"})
        approach = robot.move_to_pose(target, context.speed)
        result = finish_step(context, self.name, approach)
        details["search_and_grasp_s"] = robot.get_state().time - started
        return StepResult(result.outcome, self.name, robot.get_state().time - started, result.holding_object,
                          result.error, {**result.details, **details})

    def _clearance(self, context: StepContext, now: Pose, target: Pose) -> dict | None:
        """How high things stand, in a depth frame taken now, under the hand and where the open
        fingers come down, above the point the approach brings the fingertips to; ``blocked``
        when higher than ``max_palm_rise_m`` / ``max_finger_rise_m`` (the hand would come down
        on them). ``None`` when the robot has no camera model to read depth with."""
        robot = context.robot
        camera = getattr(getattr(robot, "config", None), "camera", None)
        if camera is None:
            return None
        frame = robot.capture_frame(include_depth=True)
        if frame.depth is None:
            return None
        grasp_point = rotate_vector(_quat_conj(np.asarray(now.orientation)),
                                    np.subtract(target.position, now.position))
        clearance = approach_clearance(frame.depth, camera, grasp_point)
        if clearance is None:
            return None
        palm, fingers = clearance
        return {"position": [round(float(v), 4) for v in target.position], "palm_rise_m": round(palm, 4),
                "finger_rise_m": round(fingers, 4),
                "blocked": palm > self.config.max_palm_rise_m or fingers > self.config.max_finger_rise_m}

    def _avoided_pixels(self, avoid: Sequence[np.ndarray], pose: Pose, rgb: np.ndarray,
                        robot) -> list[tuple[float, float]]:
        """Where the refused places (base frame) are in a frame taken at ``pose``."""
        camera = getattr(getattr(robot, "config", None), "camera", None)
        if camera is None or not avoid:
            return []
        height, width = rgb.shape[:2]
        inverse = _quat_conj(np.asarray(pose.orientation))
        pixels = []
        for place in avoid:
            x, y, depth = project(rotate_vector(inverse, place - np.asarray(pose.position)), camera, width, height)
            if depth > 0:
                pixels.append((x, y))
        return pixels

    # -- servoing ------------------------------------------------------------------------

    def servo(self, context: StepContext, model: GraspModel, avoid: Sequence[np.ndarray] = ()) -> dict:
        """Servo over the object; a summary dict with ``status`` converged / lost / timeout /
        cancelled, the iterations and the final errors.

        Rotation: once the object is found, :func:`turn_candidates` says how far it lies turned
        (all the way round, not only the network's +-45 deg) and :func:`plan_turn` picks the turn
        the wrist has room for; the servo turns toward it, then, within ``FINE_TURN_RAD`` of it,
        on the mean of nine readings of the window turned around it (:func:`fine_turn`). The
        plan is made again once when the object first comes near the image centre, where the
        view of it is best."""
        c, robot = self.config, context.robot
        start = robot.get_state().time
        origin = robot.get_state().ee_pose.orientation
        plan: TurnPlan | None = None
        planned_near_centre = False
        iterations = 0
        near: tuple[float, float] | None = None  # where the object was seen last
        error_px = phi = float("nan")
        while True:
            if context.cancel.is_set():
                return {"status": "cancelled", "iterations": iterations}
            frame = robot.capture_frame(include_depth=False)
            state = robot.get_state()
            rgb = frame.rgb
            height, width = rgb.shape[:2]
            reading, q_map, angle_map = read_frame(model.model, rgb, near)
            avoided = self._avoided_pixels(avoid, frame.ee_pose, rgb, robot)
            if near is not None and _near_any((reading.x, reading.y), avoided, c.avoid_radius_px):
                near, plan, planned_near_centre = None, None, False  # drifted onto a refused place: look again
            turned = turned_about_approach(origin, state.ee_pose.orientation)
            wrist = state.joint_positions[WRIST_JOINT]
            if near is None and reading.q >= c.min_quality:
                # the first sight: of several look-alikes, the one that reads as the object
                found = find_object(model.model, rgb, q_map, c.min_quality, avoid=avoided,
                                    avoid_radius=c.avoid_radius_px)
                if found is None:
                    return {"status": "lost", "iterations": iterations, "q": reading.q,
                            "error": "nothing in view reads as the object but the places refused"}
                x, y, candidates = found
                reading, q_map, angle_map = read_frame(model.model, rgb, (x, y))
                plan = plan_turn(candidates, wrist, turned, c.wrist_margin)
            elif reading.q >= c.min_quality and (plan is None or (
                    not planned_near_centre and error_px <= c.choose_within_px)):
                planned_near_centre = error_px <= c.choose_within_px
                candidates = turn_candidates(model.model, rgb, reading.x, reading.y, c.min_quality)
                plan = plan_turn(candidates, wrist, turned, c.wrist_margin) or plan
            # Turning the end effector by +a about its approach axis turns the image content
            # counter-clockwise by a: an object the network sees turned by phi needs -phi.
            if plan is None:
                # no steady estimate yet: the network's reading at the object, unless saturated
                # (it may be half a turn off, and turning on it may run the wrist to its limit)
                fine, turn = True, (-reading.phi if abs(reading.phi) < PHI_LIMIT - 0.1 else 0.0)
            else:
                remaining = plan.turn - turned
                fine = abs(remaining) <= FINE_TURN_RAD
                turn = remaining
                if fine and reading.q >= c.min_quality:
                    # a mirrored plan leaves the object half a turn from the demonstration
                    offset = math.pi if plan.mirrored else 0.0
                    measured = fine_turn(model.model, rgb, reading.x, reading.y, remaining + offset, c.min_quality)
                    turn = remaining if measured is None else wrap_angle(measured - offset)
            iterations += 1
            near = (reading.x, reading.y)
            ex, ey = reading.x - (width - 1) / 2, reading.y - (height - 1) / 2
            error_px, phi = math.hypot(ex, ey), -turn
            converged = fine and error_px <= c.position_tolerance_px and abs(turn) <= c.angle_tolerance_rad
            speed = 0.0 if converged else c.max_linear_speed * bezier_speed(error_px / c.saturation_px, c.bezier)
            omega = 0.0 if converged else math.copysign(
                c.max_angular_speed * bezier_speed(abs(turn) / PHI_LIMIT, c.bezier), turn)
            # image right = EE +y, image down = EE -x
            vx, vy = (-ey / error_px * speed, ex / error_px * speed) if error_px > 1e-9 else (0.0, 0.0)
            self._publish(context, frame.rgb, q_map, angle_map, reading, plan is not None and plan.mirrored,
                          turn, iterations, (vx, vy, omega), state.time - start)
            if reading.q < c.min_quality:
                return {"status": "lost", "iterations": iterations, "q": reading.q,
                        "error": f"the object is not in view (best Q {reading.q:.2f} < {c.min_quality})"}
            if converged:
                robot.wait_until_idle(timeout=5.0)  # the last command runs out and the arm settles
                return {"status": "converged", "iterations": iterations, "error_px": error_px, "phi": phi,
                        "mirrored": plan is not None and plan.mirrored, "search_s": state.time - start,
                        "q": reading.q}
            if state.time - start > c.timeout_s:
                return {"status": "timeout", "iterations": iterations, "error_px": error_px, "phi": phi,
                        "error": f"the servo did not settle in {c.timeout_s:g} s (still {error_px:.0f} px, "
                                 f"{math.degrees(phi):.0f} deg off)"}
            robot.set_ee_velocity((vx, vy, 0.0), omega, frame="tool", duration=1.5 * c.period_s)
            robot.wait(c.period_s)

    def _publish(self, context: StepContext, rgb, q_map, angle_map, reading: Reading, mirrored: bool,
                 turn: float, iteration: int, velocity, elapsed: float) -> None:
        """``turn``: the turn about the approach axis still to make (rad); ``mirrored``: whether
        the plan ends with the object half a turn from the demonstration."""
        details = {"iteration": iteration, "q": round(reading.q, 4), "x": round(reading.x, 1),
                   "y": round(reading.y, 1), "phi": round(reading.phi, 4), "turn": round(turn, 4),
                   "mirrored": mirrored,
                   "velocity": [round(v, 4) for v in velocity], "elapsed_s": round(elapsed, 3)}
        self.live = LiveView(rgb, q_map, angle_map, reading, mirrored, context.step.step_id, time.time(), details)
        context.emit({"type": "smart_grasp", **details})
