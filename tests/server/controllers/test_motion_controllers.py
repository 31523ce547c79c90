"""Joint and Cartesian controllers replay a recorded pick-and-place on the real simulated Panda."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from server.controllers import (
    Outcome,
    StepContext,
    StepTarget,
    UnknownController,
    choose_controller,
    default_registry,
)
from sim_backend.sim_panda import top_down_orientation

from .conftest import OBJECT, in_bin


def replay(robot, steps, controller_for) -> list:
    registry = default_registry()
    results = []
    for step in steps:
        controller = registry.get(controller_for(step))
        results.append(controller.execute(StepContext(robot=robot, step=step, steps=steps)))
    return results


@pytest.mark.parametrize("controller", ["joint", "cartesian"])
def test_replaying_the_demonstration_puts_the_object_in_the_bin(robot, demonstration, controller):
    results = replay(robot, demonstration, lambda step: controller)
    assert [r.outcome for r in results] == [Outcome.SUCCEEDED] * 4
    assert results[1].holding_object == OBJECT
    robot.wait(1.0)
    assert in_bin(robot, OBJECT)


def path_deviation(robot, start, goal) -> float:
    path = np.array([pos for _, pos in robot.last_motion_path()])
    a, b = np.asarray(start), np.asarray(goal)
    t = np.clip((path - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
    return float(np.linalg.norm(path - (a + t[:, None] * (b - a)), axis=1).max())


def test_cartesian_moves_stay_on_the_line_and_joint_moves_do_not(robot, demonstration):
    registry = default_registry()
    target = demonstration[2]  # over the bin, from the ready pose
    deviations = {}
    for name in ("cartesian", "joint"):
        robot.home()
        start = robot.get_state().ee_pose.position
        result = registry.get(name).execute(StepContext(robot=robot, step=target, steps=demonstration))
        assert result.outcome is Outcome.SUCCEEDED
        deviations[name] = path_deviation(robot, start, target.ee_position)
    assert deviations["cartesian"] < 0.002
    assert deviations["joint"] > 0.005


def test_a_pick_that_closes_on_nothing_is_reported_missed(robot, demonstration):
    robot.set_object_pose(OBJECT, (0.65, -0.1), yaw=0.0)  # someone moved it away
    results = replay(robot, demonstration[:2], lambda step: "cartesian")
    assert results[1].outcome is Outcome.MISSED
    assert results[1].error == "object not held"


def test_cartesian_step_with_an_unreachable_line_is_refused_before_moving(robot, demonstration):
    bad = StepTarget(index=0, action="move", ee_position=(0.84, 0.6, 0.05),
                     ee_orientation=top_down_orientation(0.0),
                     joint_positions=demonstration[0].joint_positions)
    before = np.array(robot.get_state().joint_positions)
    result = default_registry().get("cartesian").execute(StepContext(robot=robot, step=bad, steps=[bad]))
    assert result.outcome is Outcome.REFUSED and "out of reach" in result.error
    assert np.max(np.abs(np.array(robot.get_state().joint_positions) - before)) < 1e-4


def test_cancelling_a_step_stops_the_robot_and_reports_cancelled(robot, demonstration):
    context = StepContext(robot=robot, step=demonstration[2], steps=demonstration, speed=0.1)
    results = []
    thread = threading.Thread(target=lambda: results.append(default_registry().get("joint").execute(context)))
    thread.start()
    robot.wait(0.3)
    context.cancel.set()
    robot.stop()
    thread.join(10)
    assert results[0].outcome is Outcome.CANCELLED


def test_controller_choice_run_override_beats_step_override_beats_default():
    step = StepTarget(index=1, action="pick", ee_position=(0.5, 0, 0.1), ee_orientation=(1, 0, 0, 0),
                      joint_positions=(0.0,) * 7)
    assert choose_controller(step) == "smart_grasp"  # the default for picks
    overridden = StepTarget(**{**step.__dict__, "controller": "joint"})
    assert choose_controller(overridden) == "joint"
    assert choose_controller(overridden, {1: "cartesian"}) == "cartesian"
    assert choose_controller(overridden, {0: "cartesian"}) == "joint"


def test_unknown_controller_names_the_known_ones():
    with pytest.raises(UnknownController, match="cartesian, joint"):
        default_registry().get("telepathy")
