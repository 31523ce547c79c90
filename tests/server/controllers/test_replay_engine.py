"""The replay engine on the real simulated Panda: whole runs, ranges, pause/resume, stop, e-stop,
busy robot, and controller switches that take effect when a step starts."""

from __future__ import annotations

import threading

import pytest

from server.controllers import Controller, Outcome, StepResult, UnknownController, default_registry
from server.errors import InvalidRequest
from server.services.events import EventBus
from server.services.replay import ReplayEngine, ReplayPlan, ReplayStatus
from server.services.robot import EStopEngaged, RobotService
from sim_backend.robot import RobotBusy

from .conftest import OBJECT, in_bin


@pytest.fixture
def service(robot):
    svc = RobotService(robot, camera_fps=10)
    yield svc
    svc.clear_estop()
    svc.close()


def plan(demonstration, indices=None, **kwargs) -> ReplayPlan:
    return ReplayPlan(1, demonstration, list(range(len(demonstration))) if indices is None else indices,
                      **kwargs)


def test_a_whole_replay_puts_the_object_in_the_bin_and_records_each_step(robot, service, demonstration):
    updates = []
    engine = ReplayEngine(service, default_registry(), on_update=lambda run: updates.append(run.status))
    run = engine.start(plan(demonstration))
    engine.wait()
    assert run.status is ReplayStatus.SUCCEEDED
    assert [r["outcome"] for r in run.results] == ["succeeded"] * 4
    assert [r["controller"] for r in run.results] == ["joint", "cartesian", "joint", "cartesian"]
    assert run.results[1]["holding_object"] == OBJECT
    assert updates[-1] is ReplayStatus.SUCCEEDED
    service.robot.wait(1.0)
    assert in_bin(robot, OBJECT)  # the scene is the simulator's, not the guarded robot's


def test_replaying_a_single_step_moves_only_that_step(service, demonstration):
    engine = ReplayEngine(service, default_registry())
    run = engine.start(plan(demonstration, [2]))
    engine.wait()
    assert [r["index"] for r in run.results] == [2]
    reached = service.state().ee_pose.position
    assert reached == pytest.approx(demonstration[2].ee_position, abs=0.002)


def test_jogging_during_a_replay_is_refused(service, demonstration):
    engine = ReplayEngine(service, default_registry())
    engine.start(plan(demonstration, speed=0.3))
    with pytest.raises(RobotBusy):
        service.jog((0.01, 0, 0), 0.0, "base", 1.0)
    engine.stop()
    assert engine.wait().status is ReplayStatus.STOPPED


def test_pause_then_resume_finishes_the_run(service, demonstration):
    engine = ReplayEngine(service, default_registry())
    run = engine.start(plan(demonstration, speed=0.5))
    service.robot.wait(0.4)
    engine.pause()
    service.robot.wait(0.3)
    assert run.status is ReplayStatus.PAUSED
    held = service.state().joint_positions
    service.robot.wait(0.5)
    assert service.state().joint_positions == pytest.approx(held, abs=1e-3)  # not moving
    engine.resume()
    engine.wait()
    assert run.status is ReplayStatus.SUCCEEDED
    assert [r["outcome"] for r in run.results] == ["succeeded"] * 4  # the paused step was redone


def test_estop_halts_the_replay_and_refuses_new_ones_until_cleared(service, demonstration):
    engine = ReplayEngine(service, default_registry())
    run = engine.start(plan(demonstration, speed=0.3))
    service.robot.wait(0.3)
    service.estop()
    assert engine.wait().status is ReplayStatus.STOPPED
    with pytest.raises(EStopEngaged):
        engine.start(plan(demonstration))
    service.clear_estop()
    assert engine.start(plan(demonstration, [0])) is not run
    engine.wait()


class LateVerdictServo(Controller):
    """A closed loop whose verdict for the frame it was reading when the e-stop came is "lost"
    (with the simulation faster than real time, the e-stop lands mid-iteration): it reports a
    failure, not a cancellation, as Smart grasp's servo did."""

    name = "late_verdict"

    def __init__(self) -> None:
        self.started = threading.Event()

    def execute(self, context):
        self.started.set()
        context.cancel.wait(30)
        context.robot.wait(0.05)  # the rest of the iteration
        return StepResult(Outcome.FAILED, self.name, 0.1, error="the object is not in view",
                          details={"servo": {"status": "lost"}})


def test_an_e_stopped_step_ends_stopped_whatever_its_controller_reports(service, demonstration):
    registry = default_registry()
    servo = registry.register(LateVerdictServo())
    engine = ReplayEngine(service, registry)
    run = engine.start(plan(demonstration, [0, 1], overrides={1: servo.name}))
    while not servo.started.wait(0.01) and not run.status.finished:
        pass
    service.estop()
    assert engine.wait().status is ReplayStatus.STOPPED
    assert run.error is None
    assert [r["outcome"] for r in run.results] == ["succeeded"]  # step 1 has no failed result


def test_switching_a_steps_controller_during_the_run_applies_when_that_step_starts(service, demonstration):
    overrides: dict[int, str] = {}
    engine = ReplayEngine(service, default_registry(),
                          step_override=lambda step: overrides.get(step.index))
    events = []
    run = engine.start(plan(demonstration, speed=0.5))
    while run.current_index in (None, 0) and not run.status.finished:
        events.append(run.current_index)
        service.robot.wait(0.02)
    overrides[2] = "cartesian"  # the operator edits step 2 while step 1 runs
    engine.wait()
    assert [r["controller"] for r in run.results] == ["joint", "cartesian", "cartesian", "cartesian"]


def test_bad_plans_are_refused(service, demonstration):
    engine = ReplayEngine(service, default_registry())
    with pytest.raises(InvalidRequest, match="nothing to replay"):
        engine.start(plan(demonstration, []))
    with pytest.raises(InvalidRequest, match="unknown controller"):
        engine.start(plan(demonstration, overrides={1: "telepathy"}))
    assert engine.active is None


def test_progress_and_step_results_are_published(service, demonstration):
    import asyncio
    import threading

    bus = EventBus()
    seen: list[dict] = []
    subscribed = threading.Event()

    async def listen() -> None:
        subscription = bus.subscribe()
        subscribed.set()
        while True:
            event = await asyncio.wait_for(subscription.get(), 30)
            seen.append(event)
            if event["type"] == "replay_progress" and event["data"]["status"] == "succeeded":
                return

    listener = threading.Thread(target=asyncio.run, args=(listen(),))
    listener.start()
    subscribed.wait(5)
    engine = ReplayEngine(service, default_registry(), events=bus)
    engine.start(plan(demonstration, [0, 1]))
    engine.wait()
    listener.join(30)
    types = [event["type"] for event in seen]
    assert types.count("step_result") == 2
    assert [e["data"]["index"] for e in seen if e["type"] == "step_result"] == [0, 1]
    assert seen[-1]["data"]["done"] == 2


def test_estop_halts_the_arm_within_a_tenth_of_a_second_of_robot_time(service, demonstration):
    import numpy as np

    engine = ReplayEngine(service, default_registry())
    engine.start(plan(demonstration, [2]))  # a long joint move over to the bin, at full speed
    service.robot.wait(0.25)
    before = np.array(service.state().joint_positions)
    service.robot.wait(0.02)
    speed_before = np.abs(np.array(service.state().joint_positions) - before).max() / 0.02
    service.estop()
    service.robot.wait(0.1)
    halted = np.array(service.state().joint_positions)
    service.robot.wait(0.02)
    speed_after = np.abs(np.array(service.state().joint_positions) - halted).max() / 0.02
    assert speed_before > 0.5  # rad/s: it was really moving
    assert speed_after < 0.01
    assert engine.wait().status is ReplayStatus.STOPPED


def test_the_default_controller_per_action_is_configurable(service, demonstration):
    engine = ReplayEngine(service, default_registry(),
                          defaults={"move": "cartesian", "pick": "joint", "place": "joint"})
    run = engine.start(plan(demonstration))
    engine.wait()
    assert [r["controller"] for r in run.results] == ["cartesian", "joint", "cartesian", "joint"]


def test_a_default_naming_an_unknown_controller_is_refused_before_moving(service, demonstration):
    engine = ReplayEngine(service, default_registry(),
                          defaults={"move": "telepathy", "pick": "joint", "place": "joint"})
    with pytest.raises(UnknownController):
        engine.start(plan(demonstration))
    assert engine.active is None
