"""The replay engine: executes a demonstration (all of it, a range, or one step) through the
controllers, one step at a time, with pause / resume / stop, and reports every step's outcome.

A replay is one motion of the :class:`RobotService`, so nothing else moves the robot while it
runs (a jog gets 409) and the e-stop halts it like any motion. The controller of each step is
chosen when that step starts — per-run override > the step's own override (read fresh, so an
edit during the run counts) > the default for its action. Before a run starts, the declared needs
of every step's controller (camera, depth, trained model, tool: ``Controller.needs``) are checked,
and a run that could not finish for want of one is refused with a 409 naming it.
"""

from __future__ import annotations

import enum
import itertools
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from server.controllers import (
    DEFAULT_CONTROLLERS,
    ControllerRegistry,
    HasModel,
    Outcome,
    StepContext,
    StepResult,
    StepTarget,
    UnknownController,
    choose_controller,
    unmet_needs,
)
from server.errors import Conflict, InvalidRequest
from server.services.events import EventBus
from server.services.robot import RobotService
from sim_backend.robot import MIN_SPEED, MotionResult, MotionStatus

log = logging.getLogger(__name__)


class ReplayStatus(str, enum.Enum):
    RUNNING = "running"
    PAUSED = "paused"
    SUCCEEDED = "succeeded"
    FAILED = "failed"
    """A step was refused, failed, or missed its object; the run ends there."""
    STOPPED = "stopped"

    @property
    def finished(self) -> bool:
        return self in (ReplayStatus.SUCCEEDED, ReplayStatus.FAILED, ReplayStatus.STOPPED)


@dataclass
class ReplayPlan:
    demonstration_id: int | None
    steps: list[StepTarget]
    """The whole demonstration, in order."""
    indices: list[int]
    """Which steps to run, in order."""
    speed: float = 1.0
    overrides: dict[int, str] = field(default_factory=dict)
    """Controller per step index, for this run only."""


@dataclass
class ReplayRun:
    run_id: int
    plan: ReplayPlan
    status: ReplayStatus = ReplayStatus.RUNNING
    current_index: int | None = None
    results: list[dict] = field(default_factory=list)
    holding: str | None = None
    """What the run carries since its last successful pick (cleared by a place)."""
    error: str | None = None
    started_at: float = field(default_factory=time.time)
    finished_at: float | None = None

    def progress(self) -> dict:
        return {"run_id": self.run_id, "demonstration_id": self.plan.demonstration_id,
                "status": self.status.value, "current_step": self.current_index,
                "done": len(self.results), "total": len(self.plan.indices), "error": self.error}


def result_record(index: int, step: StepTarget, result: StepResult) -> dict:
    return {"index": index, "step_id": step.step_id, "action": step.action,
            "controller": result.controller, "outcome": result.outcome.value,
            "duration": result.duration, "holding_object": result.holding_object,
            "error": result.error, "details": result.details,
            # a pick that missed asks for another example of the step (seed 001, section 6)
            "wants_example": step.action == "pick" and result.outcome is Outcome.MISSED}


class ReplayEngine:
    def __init__(
        self,
        robot_service: RobotService,
        registry: ControllerRegistry,
        events: EventBus | None = None,
        step_override: Callable[[StepTarget], str | None] | None = None,
        on_update: Callable[[ReplayRun], None] | None = None,
        defaults: dict[str, str] | None = None,
        has_model: HasModel | None = None,
    ) -> None:
        """``step_override`` reads a step's current controller override (from the database),
        ``on_update`` persists a run after every change of its status or results, ``has_model``
        says whether a step has a trained model of a kind (none without it)."""
        self.robot_service = robot_service
        self.registry = registry
        self.events = events
        self.step_override = step_override
        self.on_update = on_update
        self.defaults = dict(defaults or DEFAULT_CONTROLLERS)
        """Controller per action when neither the run nor the step says otherwise."""
        self.has_model: HasModel = has_model or (lambda kind, step_id: False)
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        self._active: ReplayRun | None = None
        self._pause = threading.Event()
        self._resume = threading.Event()
        self._stop = threading.Event()
        self._step_cancel: threading.Event | None = None
        """The running step's cancellation: set on pause, stop and e-stop, so that a closed-loop
        controller ends its loop (the others end with their interrupted motion)."""
        robot_service.on_halt(self._cancel_step)

    @property
    def active(self) -> ReplayRun | None:
        return self._active

    # -- control ---------------------------------------------------------------------------
    def start(self, plan: ReplayPlan, run_id: int | None = None) -> ReplayRun:
        """Start ``plan`` in the background. Raises InvalidRequest (empty plan, unknown
        controller, bad speed), Conflict (a step's controller lacks what it needs), RobotBusy or
        EStopEngaged (409)."""
        if not plan.indices:
            raise InvalidRequest("nothing to replay: the demonstration has no steps in that range")
        if not MIN_SPEED <= plan.speed <= 1:
            raise InvalidRequest(f"speed must be in [{MIN_SPEED:g}, 1], got {plan.speed:g}")
        for name in self.defaults.values():
            self.registry.get(name)  # a misconfigured default fails loudly, before anything moves
        for index, name in plan.overrides.items():
            if not 0 <= index < len(plan.steps):
                raise InvalidRequest(f"controller override for step {index}, which does not exist")
            try:
                self.registry.get(name)
            except UnknownController as exc:
                raise InvalidRequest(str(exc)) from None
        problems = self.unmet_needs(plan)
        if problems:
            raise Conflict("the replay cannot start: " + "; ".join(problems))
        with self._lock:
            run = ReplayRun(run_id if run_id is not None else next(self._ids), plan)
            self._pause.clear()
            self._resume.clear()
            self._stop.clear()
            self.robot_service.run_motion("replay", lambda: self._execute(run), wait=False)
            self._active = run
        return run

    def unmet_needs(self, plan: ReplayPlan) -> list[str]:
        """For each step of ``plan`` whose controller lacks something it needs, a sentence saying
        what (steps counted from 1, as the page lists them)."""
        problems = []
        for index in plan.indices:
            step = self._current(plan.steps[index])
            name = choose_controller(step, plan.overrides, self.defaults)
            try:
                controller = self.registry.get(name)
            except UnknownController:
                continue  # a step's own stale override: the step is refused when it comes, and says why
            missing = unmet_needs(controller.needs, step, self.robot_service.robot, self.has_model)
            if missing:
                problems.append(f"step {index + 1} ({step.action}) with the {name} controller needs "
                                + " and ".join(missing))
        return problems

    def _current(self, step: StepTarget) -> StepTarget:
        """``step`` with its controller override as it is now (edited since the run started?)."""
        if self.step_override is None:
            return step
        return StepTarget(**{**step.__dict__, "controller": self.step_override(step)})

    def pause(self) -> ReplayRun:
        run = self._require_active()
        self._pause.set()
        self._resume.clear()
        self._cancel_step()
        self.robot_service.robot.stop()  # the current step is cancelled and redone on resume
        return run

    def resume(self) -> ReplayRun:
        run = self._require_active()
        if self.robot_service.estop_engaged:
            raise Conflict("the emergency stop is engaged: clear it before resuming")
        self._pause.clear()
        self._resume.set()
        return run

    def stop(self) -> ReplayRun:
        run = self._require_active()
        self._stop.set()
        self._resume.set()
        self.robot_service.stop()
        return run

    def _cancel_step(self) -> None:
        cancel = self._step_cancel
        if cancel is not None:
            cancel.set()

    def wait(self, timeout: float = 60.0) -> ReplayRun | None:
        """Wait for the active run to finish (tests, scripts)."""
        deadline = time.monotonic() + timeout
        run = self._active
        while run is not None and not run.status.finished and time.monotonic() < deadline:
            time.sleep(0.01)
        return run

    def _require_active(self) -> ReplayRun:
        run = self._active
        if run is None or run.status.finished:
            raise Conflict("no replay is running")
        return run

    # -- execution (the robot service's motion thread) -------------------------------------
    def _execute(self, run: ReplayRun) -> MotionResult:
        started = time.monotonic()
        self._update(run)
        try:
            for index in run.plan.indices:
                if not self._run_step(run, index):
                    break
            else:
                run.status = ReplayStatus.SUCCEEDED
        except Exception as exc:  # noqa: BLE001 - a bug must end the run, visibly
            log.exception("replay %d crashed", run.run_id)
            run.status, run.error = ReplayStatus.FAILED, f"internal error: {exc!r}"
        run.current_index = None
        run.finished_at = time.time()
        self._update(run)
        status = MotionStatus.STOPPED if run.status is ReplayStatus.STOPPED else MotionStatus.COMPLETED
        return MotionResult(status, time.monotonic() - started, {"replay": run.run_id})

    def _run_step(self, run: ReplayRun, index: int) -> bool:
        """Execute one step (again after each pause); false if the run ends here."""
        step = run.plan.steps[index]
        while True:
            if self._stop.is_set() or self.robot_service.estop_engaged:
                run.status = ReplayStatus.STOPPED
                return False
            if self._pause.is_set():
                run.status = ReplayStatus.PAUSED
                self._update(run)
                self._resume.wait()
                continue
            run.status, run.current_index = ReplayStatus.RUNNING, index
            self._update(run)
            current = self._current(step)
            name = choose_controller(current, run.plan.overrides, self.defaults)
            try:
                controller = self.registry.get(name)
            except UnknownController as exc:
                result = StepResult(Outcome.REFUSED, name, 0.0, error=str(exc))
            else:
                cancel = self._step_cancel = threading.Event()
                context = StepContext(robot=self.robot_service.robot, step=current, steps=run.plan.steps,
                                      cancel=cancel, speed=run.plan.speed, emit=self._emitter(run, index),
                                      holding=run.holding)
                result = controller.execute(context)
                interrupted = cancel.is_set() or self.robot_service.estop_engaged
                if result.outcome is not Outcome.SUCCEEDED and interrupted:
                    # stopped, paused or e-stopped mid-step: whatever the controller made of the
                    # interruption (a servo's last verdict, a refused command), the step was cancelled
                    result = replace(result, outcome=Outcome.CANCELLED)
            if result.outcome is Outcome.CANCELLED and self._pause.is_set() and not self._stop.is_set():
                continue  # paused mid-step: redo it from where the arm is now
            if result.outcome is Outcome.CANCELLED:
                run.status = ReplayStatus.STOPPED
                return False
            if result.outcome is Outcome.SUCCEEDED and step.action in ("pick", "place"):
                run.holding = result.holding_object if step.action == "pick" else None
            record = result_record(index, step, result)
            run.results.append(record)
            self._publish("step_result", {"run_id": run.run_id, **record})
            if result.outcome is not Outcome.SUCCEEDED:
                run.status = ReplayStatus.FAILED
                # numbered as the operator's list numbers them (from 1), not by index or id
                run.error = f"step {index + 1} ({step.action}) {result.outcome.value}: {result.error}"
                return False
            return True

    def _emitter(self, run: ReplayRun, index: int) -> Callable[[dict], None]:
        def emit(event: dict) -> None:
            self._publish("controller", {"run_id": run.run_id, "index": index, **event})
        return emit

    def _update(self, run: ReplayRun) -> None:
        self._publish("replay_progress", run.progress())
        if self.on_update is not None:
            try:
                self.on_update(run)
            except Exception:  # noqa: BLE001 - a storage hiccup must not stop the robot mid-step
                log.exception("could not store the state of replay %d", run.run_id)

    def _publish(self, event_type: str, data: dict) -> None:
        if self.events is not None:
            self.events.publish(event_type, data)
