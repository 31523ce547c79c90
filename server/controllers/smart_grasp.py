"""The Smart grasp controller (seed 001, section 4.3): find the object wherever it lies and grasp
it as demonstrated.

A pick step's demonstration is the hover pose ``p_hover`` (the step before the pick, whose wrist
frame the step's GraspNet learned from, with the object at the image centre) and the grasp pose
``p_target``. At replay, starting at ``p_hover``, the controller servos (the loop here: observe a
wrist frame, :meth:`GraspServo.update <server.controllers.grasp_servo.GraspServo.update>`, command
the twist, wait one period) until the law converges, the object is lost or a timeout passes. Then,
unless the wrist camera's depth shows something too tall where the hand would come down (then it
avoids that place and searches again), it performs the demonstrated relative motion
``p_hover -> p_target`` in the end effector frame, closes the gripper and reports whether the
object is held.

What the controller sees is :mod:`server.controllers.grasp_perception`, how it acts on it
:mod:`server.controllers.grasp_servo`.

The controller uses the latest model of the step (a checkpoint of a run still training will do:
section 3.5). A pick step without a model falls back to another controller (Cartesian by
default) and the result says so.
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from server.controllers.base import (
    Controller,
    Converged,
    Lost,
    Needs,
    Outcome,
    StepContext,
    StepResult,
)
from server.controllers.depth import approach_clearance, project
from server.controllers.grasp_perception import WRIST_JOINT, Reading
from server.controllers.grasp_servo import (
    GraspServo,
    ServoConfig,
    ServoObservation,
    ServoView,
    model_threshold,
)
from server.controllers.motion import CartesianController, error_outcome, finish_step
from server.core.vocabulary import CONTROLLER_ACTIONS
from server.geometry import quaternion_conjugate, relative_target, rotate_vector
from sim_backend.robot import MotionRefused, Pose, RobotError
from workers.graspnet import GraspNet

log = logging.getLogger(__name__)

class GraspModel(NamedTuple):
    model: GraspNet
    run_id: int
    iteration: int
    symmetry: int = 1
    """The object's rotational symmetry the model was trained for (0: round)."""
    background_q: float | None = None
    """The model's highest Q on its demonstration's hover frame away from the object."""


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


class LoopRate:
    """How fast a control loop ran: iterations per wall second, and the wall time its law took
    per iteration (the frame's network, mostly), for the step's result."""

    def __init__(self) -> None:
        self.started = time.perf_counter()
        self.iterations = 0
        self.compute_s = 0.0

    @contextlib.contextmanager
    def computing(self) -> Iterator[None]:
        begun = time.perf_counter()
        try:
            yield
        finally:
            self.iterations += 1
            self.compute_s += time.perf_counter() - begun

    def summary(self) -> dict:
        elapsed = time.perf_counter() - self.started
        return {"loop_hz": round(self.iterations / elapsed, 2) if elapsed > 0 else None,
                "compute_ms": round(1000 * self.compute_s / self.iterations, 1) if self.iterations else None}


class SmartGraspController(Controller):
    name = "smart_grasp"
    description = ("closed-loop grasp with the step's GraspNet: servos over the object seen in the "
                   "wrist camera, then repeats the demonstrated approach and grasps; falls back to "
                   "Cartesian for a pick step without a trained model")
    needs = Needs(actions=CONTROLLER_ACTIONS["smart_grasp"], wrist_camera=True, depth=True, model="graspnet",
                  model_optional=True,
                  tool="parallel_gripper")

    def __init__(self, models: ModelSource, config: ServoConfig | None = None,
                 fallback: Controller | None = None) -> None:
        self.models = models
        self.config = config or ServoConfig()
        self.fallback = fallback or CartesianController()
        self.live = LiveView()

    # -- the step ------------------------------------------------------------------------

    def execute(self, context: StepContext) -> StepResult:
        step, robot = context.step, context.robot
        # the engine checks needs at run start; a direct call may not
        if step.action not in self.needs.actions:
            return StepResult(Outcome.REFUSED, self.name, 0.0,
                              error=f"smart_grasp runs pick steps only, this is a {step.action!r} step")
        hover = context.previous
        model = self.models(step.step_id) if step.step_id is not None else None
        if model is None or hover is None:
            why = (f"pick step {step.index + 1} has no trained model yet" if hover is not None
                   else "the pick step has no hover step before it")
            result = self.fallback.execute(context)
            return StepResult(result.outcome, result.controller, result.duration, result.holding_object,
                              result.error, {**result.details, "fallback_from": self.name,
                                             "fallback_reason": why})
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
        details: dict = {"model": {"run_id": model.run_id, "iteration": model.iteration,
                                   "symmetry": model.symmetry,
                                   "threshold": round(model_threshold(self.config, model.background_q), 3)}}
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
        camera = robot.camera_model
        if camera is None:
            return None
        frame = robot.capture_frame(include_depth=True)
        if frame.depth is None:
            return None
        grasp_point = rotate_vector(quaternion_conjugate(now.orientation),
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
        camera = robot.camera_model
        if camera is None or not avoid:
            return []
        height, width = rgb.shape[:2]
        inverse = quaternion_conjugate(pose.orientation)
        pixels = []
        for place in avoid:
            x, y, depth = project(rotate_vector(inverse, place - np.asarray(pose.position)), camera, width,
                                  height)
            if depth > 0:
                pixels.append((x, y))
        return pixels

    # -- servoing ------------------------------------------------------------------------

    def servo(self, context: StepContext, model: GraspModel, avoid: Sequence[np.ndarray] = ()) -> dict:
        """Servo over the object (the law: :class:`~server.controllers.grasp_servo.GraspServo`);
        a summary dict with ``status`` converged / lost / timeout / cancelled, the iterations and
        the final errors. The loop: observe, update, publish, command, wait one period."""
        c, robot = self.config, context.robot
        start = robot.get_state().time
        law = GraspServo(model.model, c, origin=robot.get_state().ee_pose.orientation,
                         symmetry=model.symmetry,
                         min_quality=model_threshold(c, model.background_q))
        rate = LoopRate()
        while True:
            if context.cancel.is_set():
                return {"status": "cancelled", "iterations": law.iterations, **rate.summary()}
            frame = robot.capture_frame(include_depth=False)
            state = robot.get_state()
            avoided = self._avoided_pixels(avoid, frame.ee_pose, frame.rgb, robot)
            with rate.computing():
                verdict = law.update(ServoObservation(frame.rgb, state.ee_pose.orientation,
                                                      state.joint_positions[WRIST_JOINT], avoided))
            if law.view is not None:
                self._publish(context, frame.rgb, law.view, state.time - start)
            if isinstance(verdict, Lost):
                return {"status": "lost", **verdict.details, "error": verdict.reason, **rate.summary()}
            if isinstance(verdict, Converged):
                robot.wait_until_idle(timeout=5.0)  # the last command runs out and the arm settles
                return {"status": "converged", **verdict.details, "search_s": state.time - start,
                        **rate.summary()}
            if law.iterations >= c.max_iterations:
                return {"status": "timeout", "iterations": law.iterations, "error_px": law.error_px,
                        "phi": law.phi, **rate.summary(),
                        "error": f"the servo did not settle in {c.max_iterations} iterations (still "
                                 f"{law.error_px:.0f} px, {np.degrees(law.phi):.0f} deg off)"}
            robot.set_ee_velocity(verdict.linear, verdict.angular_z, frame=verdict.frame,
                                  duration=1.5 * c.period_s)
            robot.wait(c.period_s)

    def _publish(self, context: StepContext, rgb: np.ndarray, view: ServoView, elapsed: float) -> None:
        reading = view.reading
        details = {"iteration": view.iteration, "q": round(reading.q, 4), "x": round(reading.x, 1),
                   "y": round(reading.y, 1), "phi": round(reading.phi, 4), "turn": round(view.turn, 4),
                   "mirrored": view.mirrored,
                   "velocity": [round(v, 4) for v in view.velocity], "elapsed_s": round(elapsed, 3)}
        self.live = LiveView(rgb, view.q_map, view.angle_map, reading, view.mirrored, context.step.step_id,
                             time.time(), details)
        context.emit({"type": "smart_grasp", **details})
