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

Rotation within the wrist's limits. Objects may lie turned by up to +-160 deg, and the last joint
turns +-166 deg in all, so from a demonstration with the wrist far from the middle of its range
the robot cannot always turn the short way round. As section 6 suggests, the controller can then
servo on the *mirrored* image (turned by 180 deg about the image centre): a parallel gripper
grasps an object turned by ``t`` the same as one turned by ``t - 180 deg`` (right for grasps at the
object's centre). The mirrored reading is used from the start when it needs the smaller turn, or
from the moment the wrist nears its limit.

The controller uses the latest model of the step (a checkpoint of a run still training will do:
section 3.5). A pick step without a model falls back to another controller (Cartesian by
default) and the result says so.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable, NamedTuple

import numpy as np
import torch

from sim_backend.robot import MotionRefused, MotionStatus, Pose, RobotError

from server.controllers.base import Controller, Outcome, StepContext, StepResult
from server.controllers.motion import CartesianController, finish_step
from workers.graspnet import PHI_LIMIT, GraspNet, cell_to_pixel, decode_angle, frame_to_tensor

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
    """Which reading to servo on (plain or mirrored) is chosen afresh each iteration until the
    object is this close to the image centre."""
    wrist_margin: float = 0.15
    """rad before the wrist's limit at which the controller turns to the mirrored reading."""
    bezier: tuple[float, float] = (0.6, 1.0)
    """Inner control values of the cubic Bézier speed profile from (0, 0) to (1, 1)."""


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
    """Image position of the best window's centre, px (sub-cell), in the unmirrored frame."""
    y: float
    q: float
    phi: float
    """Angle by which the object appears turned, rad, in [-pi/4, pi/4] (of the reading used)."""
    row: int
    col: int


def _refine(values: np.ndarray, index: int) -> float:
    """Sub-cell offset of a maximum from the parabola through it and its two neighbours."""
    if index <= 0 or index >= len(values) - 1:
        return 0.0
    left, centre, right = values[index - 1], values[index], values[index + 1]
    denom = left - 2 * centre + right
    return float(np.clip(0.5 * (left - right) / denom, -0.5, 0.5)) if denom < 0 else 0.0


def read_frame(model: GraspNet, rgb: np.ndarray, mirrored: bool = False,
               near: tuple[float, float] | None = None, radius_px: float = TRACK_RADIUS_PX,
               ) -> tuple[Reading, np.ndarray, np.ndarray]:
    """Run the network on a frame (turned by 180 deg first if ``mirrored``); returns the reading
    in the coordinates of the frame as given, and the (q, angle) maps of the frame used. With
    ``near`` (x, y in the frame as given), the best window within ``radius_px`` of it: the object
    being servoed on, not another one elsewhere in view."""
    image = rgb[::-1, ::-1] if mirrored else rgb
    x = frame_to_tensor(np.ascontiguousarray(image))
    if model.features[0].weight.is_contiguous(memory_format=torch.channels_last):
        x = x.contiguous(memory_format=torch.channels_last)
    with torch.inference_mode():
        out = model(x)[0]
    q_map = out[0].numpy()
    angle_map = decode_angle(out[1], out[2]).numpy()
    search = q_map
    if near is not None:
        height, width = rgb.shape[:2]
        nx, ny = (width - 1 - near[0], height - 1 - near[1]) if mirrored else near
        rows, cols = np.mgrid[:q_map.shape[0], :q_map.shape[1]]
        cx, cy = cell_to_pixel(rows, cols)
        inside = np.maximum(np.abs(cx - nx), np.abs(cy - ny)) <= radius_px
        if inside.any():
            search = np.where(inside, q_map, -np.inf)
    row, col = np.unravel_index(int(np.argmax(search)), q_map.shape)
    dr, dc = _refine(q_map[:, col], row), _refine(q_map[row], col)
    px, py = cell_to_pixel(row + dr, col + dc)
    if mirrored:
        height, width = rgb.shape[:2]
        px, py = width - 1 - px, height - 1 - py
    return Reading(px, py, float(q_map[row, col]), float(angle_map[row, col]), int(row), int(col)), q_map, angle_map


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
            why = (f"pick step {step.step_id} has no trained model yet" if hover is not None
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
            return StepResult(Outcome.FAILED, self.name, 0.0, error=str(exc))

    def _grasp(self, context: StepContext, model: GraspModel, hover: Pose) -> StepResult:
        robot, step = context.robot, context.step
        started = robot.get_state().time
        state = robot.get_state()
        if np.linalg.norm(np.subtract(state.ee_pose.position, hover.position)) > 0.01:
            moved = robot.move_to_pose(hover, context.speed)  # e.g. a pick step replayed on its own
            if not moved.completed:
                return finish_step(context, self.name, moved)
        search = self.servo(context, model)
        details = {"model": {"run_id": model.run_id, "iteration": model.iteration}, "servo": search}
        if search["status"] != "converged":
            robot.stop()
            outcome = Outcome.CANCELLED if search["status"] == "cancelled" else Outcome.FAILED
            return StepResult(outcome, self.name, robot.get_state().time - started,
                              error=search.get("error"), details=details)
        now = robot.get_state().ee_pose
        approach = robot.move_to_pose(relative_target(hover, step.pose, now), context.speed)
        result = finish_step(context, self.name, approach)
        details["search_and_grasp_s"] = robot.get_state().time - started
        return StepResult(result.outcome, self.name, robot.get_state().time - started, result.holding_object,
                          result.error, {**result.details, **details})

    # -- servoing ------------------------------------------------------------------------

    def servo(self, context: StepContext, model: GraspModel) -> dict:
        """Servo over the object; a summary dict with ``status`` converged / lost / timeout /
        cancelled, the iterations and the final errors."""
        c, robot = self.config, context.robot
        start = robot.get_state().time
        mirrored: bool | None = None
        iterations, switched, flips, last_sign = 0, False, 0, 0.0
        forced = 0.0  # turning the long way round: the direction, while the reading is saturated
        near: tuple[float, float] | None = None  # where the object was seen last
        error_px = phi = float("nan")
        while True:
            if context.cancel.is_set():
                return {"status": "cancelled", "iterations": iterations}
            frame = robot.capture_frame(include_depth=False)
            state = robot.get_state()
            rgb = frame.rgb
            height, width = rgb.shape[:2]
            if mirrored is None or (not switched and error_px > c.choose_within_px):
                # chosen again until the object is near the centre, where the reading is best
                mirrored = self._choose_reading(model.model, rgb, state.joint_positions[WRIST_JOINT], near)
            reading, q_map, angle_map = read_frame(model.model, rgb, mirrored, near)
            wrist = state.joint_positions[WRIST_JOINT]
            # Turning the end effector by +a about its approach axis turns the image content
            # counter-clockwise by a (and joint 7 by +a): an object seen turned by phi needs -phi.
            turn = -reading.phi
            saturated = abs(reading.phi) > PHI_LIMIT - 0.05
            if saturated:
                sign = math.copysign(1.0, reading.phi)
                flips += last_sign != 0 and sign != last_sign
                last_sign = sign
                if flips >= 2 and not switched and not forced:
                    # saturated one way, then the other: the object is seen half a turn from the
                    # demonstration, where the reading is ambiguous; the other reading is not
                    mirrored, switched = not mirrored, True
                    reading, q_map, angle_map = read_frame(model.model, rgb, mirrored, near)
                    turn = -reading.phi
                    saturated = abs(reading.phi) > PHI_LIMIT - 0.05
            if (not switched and abs(reading.phi) > c.angle_tolerance_rad
                    and abs(wrist + math.copysign(c.wrist_margin, turn)) > WRIST_LIMIT):
                # The wrist can't turn further this way: go the other way round, on the mirrored
                # reading (an object without symmetry), or on the same one (a model trained for
                # a symmetric object reads the same either way) until it no longer saturates.
                switched = True
                other, other_q, other_angle = read_frame(model.model, rgb, not mirrored, near)
                if abs(other.phi - reading.phi) > 0.2 and other.q >= c.min_quality:
                    mirrored, reading, q_map, angle_map = not mirrored, other, other_q, other_angle
                    turn = -reading.phi
                else:
                    forced = -turn
            if forced:
                if saturated and math.copysign(1.0, -reading.phi) != forced:
                    turn = forced * PHI_LIMIT
                else:
                    forced = 0.0
            iterations += 1
            near = (reading.x, reading.y)
            ex, ey = reading.x - (width - 1) / 2, reading.y - (height - 1) / 2
            error_px, phi = math.hypot(ex, ey), reading.phi
            converged = error_px <= c.position_tolerance_px and abs(phi) <= c.angle_tolerance_rad
            speed = 0.0 if converged else c.max_linear_speed * bezier_speed(error_px / c.saturation_px, c.bezier)
            omega = 0.0 if converged else math.copysign(
                c.max_angular_speed * bezier_speed(abs(phi) / PHI_LIMIT, c.bezier), turn)
            # image right = EE +y, image down = EE -x
            vx, vy = (-ey / error_px * speed, ex / error_px * speed) if error_px > 1e-9 else (0.0, 0.0)
            self._publish(context, frame.rgb, q_map, angle_map, reading, mirrored, iterations,
                          (vx, vy, omega), state.time - start)
            if reading.q < c.min_quality:
                return {"status": "lost", "iterations": iterations, "q": reading.q,
                        "error": f"the object is not in view (best Q {reading.q:.2f} < {c.min_quality})"}
            if converged:
                robot.wait_until_idle(timeout=5.0)  # the last command runs out and the arm settles
                return {"status": "converged", "iterations": iterations, "error_px": error_px, "phi": phi,
                        "mirrored": mirrored, "search_s": state.time - start, "q": reading.q}
            if state.time - start > c.timeout_s:
                return {"status": "timeout", "iterations": iterations, "error_px": error_px, "phi": phi,
                        "error": f"the servo did not settle in {c.timeout_s:g} s (still {error_px:.0f} px, "
                                 f"{math.degrees(phi):.0f} deg off)"}
            robot.set_ee_velocity((vx, vy, 0.0), omega, frame="tool", duration=1.5 * c.period_s)
            robot.wait(c.period_s)

    def _choose_reading(self, model: GraspNet, rgb: np.ndarray, wrist: float,
                        near: tuple[float, float] | None = None) -> bool:
        """Whether to servo on the mirrored frame: when it needs the smaller turn (its angle is
        not saturated and the plain one is), or, both saturated, when the plain turn's direction
        has less room left at the wrist."""
        plain, _, _ = read_frame(model, rgb, False, near)
        mirror, _, _ = read_frame(model, rgb, True, (plain.x, plain.y))  # the same object
        saturated = PHI_LIMIT - 0.1
        if abs(plain.phi) <= saturated or mirror.q < self.config.min_quality:
            return False
        if abs(mirror.phi) <= saturated:
            return True
        room = lambda turn: WRIST_LIMIT - wrist if turn > 0 else wrist + WRIST_LIMIT  # noqa: E731
        return room(-mirror.phi) > room(-plain.phi)

    def _publish(self, context: StepContext, rgb, q_map, angle_map, reading: Reading, mirrored: bool,
                 iteration: int, velocity, elapsed: float) -> None:
        details = {"iteration": iteration, "q": round(reading.q, 4), "x": round(reading.x, 1),
                   "y": round(reading.y, 1), "phi": round(reading.phi, 4), "mirrored": mirrored,
                   "velocity": [round(v, 4) for v in velocity], "elapsed_s": round(elapsed, 3)}
        if mirrored:  # the maps of the turned frame, turned back onto the frame as taken
            q_map, angle_map = q_map[::-1, ::-1].copy(), angle_map[::-1, ::-1].copy()
            reading = reading._replace(row=q_map.shape[0] - 1 - reading.row, col=q_map.shape[1] - 1 - reading.col)
        self.live = LiveView(rgb, q_map, angle_map, reading, mirrored, context.step.step_id, time.time(), details)
        context.emit({"type": "smart_grasp", **details})
