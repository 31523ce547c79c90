"""The Smart grasp controller's control law (seed 001, section 4.3): from one wrist frame at a time,
the end-effector twist that brings the object to the image centre and to its demonstrated
orientation. No robot and no loop here: :class:`GraspServo` keeps the servo's state between frames
and its ``update(observation)`` answers :class:`~server.controllers.base.Twist`,
:class:`~server.controllers.base.Converged` or :class:`~server.controllers.base.Lost`; the loop
that observes, commands and waits is :class:`server.controllers.smart_grasp.SmartGraspController`.

The law: run the network on the full frame, take the maximum of Q (near where the object was seen
last), and drive the end effector toward it (XY velocity in proportion to the maximum's distance
from the image centre, with a Bézier-shaped speed profile that saturates smoothly) while turning it
about the approach axis by the turn planned for the object (:mod:`server.controllers.grasp_perception`);
converged when both velocities fall below their thresholds.

No camera intrinsics and no hand-eye calibration: only the fixed mapping of image axes to end
effector axes of the wrist camera's mount (:class:`sim_backend.camera.WristCameraSpec`): image
right = EE +y, image down = EE -x, and turning the end effector by ``+a`` about its approach axis
turns the image content counter-clockwise on screen by ``a``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from server.controllers.base import Converged, Lost, Twist
from server.controllers.grasp_perception import (
    FINE_TURN_RAD,
    Reading,
    TurnPlan,
    find_object,
    fine_turn,
    near_any,
    plan_turn,
    read_frame,
    turn_candidates,
    wrap_angle,
)
from server.geometry import turned_about_approach
from workers.graspnet import PHI_LIMIT, GraspNet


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
    """A frame whose best Q is below this does not show the object, unless the model's own
    background level says a lower one will do (:attr:`quality_margin`)."""
    quality_margin: float = 0.1
    """A model's threshold is this far above the highest Q it gives its demonstration's hover
    frame away from the object (what it says of the scene without the object), within
    [``min_quality_floor``, ``min_quality``]: a model that is sure of the background also trusts
    lower peaks (the object turned, or near the image's edge, where the perspective changes it)."""
    min_quality_floor: float = 0.12
    faint_iterations: int = 15
    """A peak between half the threshold and the threshold, where the object was seen, is
    approached for up to this many iterations (closer, the view of it changes) before the object
    is declared lost."""
    mirror_penalty: float = 0.5
    """rad of turning a mirrored grasp (half a turn from the demonstration) must save to be chosen,
    for an object that looks the same after half a turn; one that does not (a mug's handle) is
    grasped mirrored only when the demonstrated side is out of the wrist's reach."""
    max_iterations: int = 80
    """Control iterations after which the search is given up (the step fails): 8 s of robot time
    at ``period_s`` on a free machine. A budget in iterations, not in time: in real time a busy CPU
    makes each iteration take longer (the frame, the network), which must cost the servo speed,
    not its success."""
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


@dataclass(frozen=True)
class ServoObservation:
    """What the law sees at one control iteration."""

    rgb: np.ndarray
    """The wrist frame, H x W x 3 uint8."""
    ee_orientation: Sequence[float]
    """The end effector's orientation when the frame was taken (quaternion xyzw, base frame)."""
    wrist: float
    """Joint 7's angle, rad (the turn the wrist has room for depends on it)."""
    avoided: Sequence[tuple[float, float]] = ()
    """Places already refused, projected into the frame (px): not to be chosen again."""


@dataclass(frozen=True)
class ServoView:
    """What the last iteration saw and commanded (for the live heat-map view and the events)."""

    q_map: np.ndarray
    angle_map: np.ndarray
    reading: Reading
    mirrored: bool
    """The plan ends with the object half a turn from the demonstration."""
    turn: float
    """The turn about the approach axis still to make, rad."""
    iteration: int
    velocity: tuple[float, float, float]
    """(vx, vy) m/s in the tool frame and omega rad/s about the approach axis."""


MIRROR_LAST_RESORT = 4 * math.pi
"""A penalty no turn the wrist can make saves: a mirrored grasp only when nothing else reaches."""


def model_threshold(config: ServoConfig, background_q: float | None) -> float:
    """The Q above which a model sees the object: ``background_q`` + the margin, within the floor
    and ``min_quality`` (``min_quality`` for a model whose background is unknown)."""
    if background_q is None:
        return config.min_quality
    return min(config.min_quality, max(config.min_quality_floor, background_q + config.quality_margin))


class GraspServo:
    """The servo's state between frames: where the object was seen last, the planned turn, the
    iterations so far. One per servo (a new search starts a new one)."""

    def __init__(self, model: GraspNet, config: ServoConfig, origin: Sequence[float], symmetry: int = 1,
                 min_quality: float | None = None) -> None:
        """``origin``: the end effector's orientation when the servo began (the plan's origin);
        ``symmetry``: the object's, as the model was trained for it (0: round, no orientation to
        align to: position only, at the demonstrated grasp angle); ``min_quality``: the model's
        threshold (:func:`model_threshold`)."""
        self.model, self.config, self.origin = model, config, origin
        self.symmetry = symmetry
        self.min_quality = config.min_quality if min_quality is None else min_quality
        self.mirror_penalty = config.mirror_penalty if symmetry >= 2 else MIRROR_LAST_RESORT
        self.faint = 0
        """Iterations in a row on a faint peak."""
        self.plan: TurnPlan | None = None
        self.planned_near_centre = False
        self.near: tuple[float, float] | None = None
        """Where the object was seen last (px)."""
        self.iterations = 0
        self.error_px = self.phi = float("nan")
        """The last distance of the object from the image centre (px) and turn still to make (rad)."""
        self.view: ServoView | None = None
        """The last iteration's view; ``None`` when the last update counted no iteration."""

    @property
    def mirrored(self) -> bool:
        return self.plan is not None and self.plan.mirrored

    def update(self, observation: ServoObservation) -> Twist | Converged | Lost:
        c, rgb, threshold = self.config, observation.rgb, self.min_quality
        self.view = None
        reading, q_map, angle_map = read_frame(self.model, rgb, self.near)
        if self.near is not None and near_any((reading.x, reading.y), observation.avoided, c.avoid_radius_px):
            # on a refused place: look again
            self.near, self.plan, self.planned_near_centre = None, None, False
        turned = turned_about_approach(self.origin, observation.ee_orientation)
        oriented = self.symmetry != 0
        if self.near is None and reading.q >= threshold:
            # the first sight: of several look-alikes, the one that reads as the object
            found = find_object(self.model, rgb, q_map, threshold, avoid=observation.avoided,
                                avoid_radius=c.avoid_radius_px, oriented=oriented)
            if found is None:
                return Lost("nothing in view reads as the object but the places refused",
                            {"iterations": self.iterations, "q": reading.q})
            x, y, candidates = found
            reading, q_map, angle_map = read_frame(self.model, rgb, (x, y))
            if oriented:
                self.plan = plan_turn(candidates, observation.wrist, turned, c.wrist_margin,
                                      self.mirror_penalty)
        elif oriented and reading.q >= threshold and (self.plan is None or (
                not self.planned_near_centre and self.error_px <= c.choose_within_px)):
            self.planned_near_centre = self.error_px <= c.choose_within_px
            candidates = turn_candidates(self.model, rgb, reading.x, reading.y, threshold)
            self.plan = (plan_turn(candidates, observation.wrist, turned, c.wrist_margin, self.mirror_penalty)
                         or self.plan)
        faint = reading.q < threshold
        fine, turn = (True, 0.0) if faint or not oriented else self._turn(reading, rgb, turned)
        self.iterations += 1
        self.near = (reading.x, reading.y)
        height, width = rgb.shape[:2]
        ex, ey = reading.x - (width - 1) / 2, reading.y - (height - 1) / 2
        self.error_px, self.phi = math.hypot(ex, ey), -turn
        converged = fine and self.error_px <= c.position_tolerance_px and abs(turn) <= c.angle_tolerance_rad
        speed = 0.0 if converged else c.max_linear_speed * bezier_speed(self.error_px / c.saturation_px,
                                                                        c.bezier)
        omega = 0.0 if converged else math.copysign(
            c.max_angular_speed * bezier_speed(abs(turn) / PHI_LIMIT, c.bezier), turn)
        # image right = EE +y, image down = EE -x
        vx, vy = ((-ey / self.error_px * speed, ex / self.error_px * speed) if self.error_px > 1e-9
                  else (0.0, 0.0))
        self.view = ServoView(q_map, angle_map, reading, self.mirrored, turn, self.iterations,
                              (vx, vy, omega))
        self.faint = self.faint + 1 if faint else 0
        if faint and (reading.q < threshold / 2 or self.faint > c.faint_iterations or converged):
            return Lost(f"the object is not in view (best Q {reading.q:.2f} < {threshold:.2f})",
                        {"iterations": self.iterations, "q": reading.q, "threshold": threshold})
        if faint:  # a faint peak where the object may be: closer, the view of it changes
            return Twist((vx, vy, 0.0), 0.0, "tool")
        if converged:
            return Converged({"iterations": self.iterations, "error_px": self.error_px, "phi": self.phi,
                              "mirrored": self.mirrored, "q": reading.q})
        return Twist((vx, vy, 0.0), omega, "tool")

    def _turn(self, reading: Reading, rgb: np.ndarray, turned: float) -> tuple[bool, float]:
        """``(fine, turn)``: the turn about the approach axis to make now (rad), and whether it is
        the fine one (near the planned turn, or no plan yet).

        Turning the end effector by +a about its approach axis turns the image content
        counter-clockwise by a: an object the network sees turned by phi needs -phi."""
        if self.plan is None:
            # no steady estimate yet: the network's reading at the object, unless saturated
            # (it may be half a turn off, and turning on it may run the wrist to its limit)
            return True, (-reading.phi if abs(reading.phi) < PHI_LIMIT - 0.1 else 0.0)
        remaining = self.plan.turn - turned
        fine = abs(remaining) <= FINE_TURN_RAD
        if not (fine and reading.q >= self.min_quality):
            return fine, remaining
        offset = math.pi if self.plan.mirrored else 0.0  # a mirrored plan: half a turn from the demonstration
        measured = fine_turn(self.model, rgb, reading.x, reading.y, remaining + offset, self.min_quality)
        return fine, (remaining if measured is None else wrap_angle(measured - offset))
