"""The Smart grasp controller on the simulated Panda: one demonstration of the duck, a shortened
training through the product's training-run code, then replays with the object moved and turned
(the reduced ``cobot bench grasp``)."""

from __future__ import annotations

import math
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from server.bench.grasp import Placement, Workcell, in_bin, run_trial
from server.controllers import Outcome, StepContext, StepTarget, default_registry
from server.controllers.grasp_perception import (
    WRIST_LIMIT,
    find_object,
    plan_turn,
    plateau_centre,
    read_frame,
    turn_candidates,
    wrap_angle,
)
from server.controllers.grasp_servo import ServoConfig, bezier_speed
from server.controllers.smart_grasp import GraspModel, SmartGraspController
from server.geometry import (
    relative_target,
    turned_about_approach,
)
from sim_backend.robot import Pose
from sim_backend.sim_panda import SimPanda, SimPandaConfig

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

OBJECT = "duck"
# (dx, dy, turn in deg) from where the duck was demonstrated: far enough and turned enough that
# the recorded grasp misses it, one of them beyond the wrist's reach the short way round
MOVES = [(0.05, -0.04, 75.0), (-0.04, 0.05, -150.0), (0.03, 0.06, 140.0)]


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    """A workcell with a demonstration of the duck and its pick step trained (500 iterations)."""
    cell = Workcell.open(tmp_path_factory.mktemp("grasp"))
    try:
        cell.robot.add_object(OBJECT, name=OBJECT, position=(0.5, 0.0), yaw=0.0)
        cell.robot.wait(0.5)
        cell.demonstrated_yaw = cell.robot.get_object(OBJECT).yaw
        demonstration_id, pick_id, hover = cell.demonstrate(OBJECT)
        training = cell.train(pick_id, {"iterations": 500, "checkpoint_every": 100})
        assert training["status"] == "succeeded", training
        cell.robot.open_gripper()
        cell.robot.home()
        cell.demo = (demonstration_id, pick_id, hover)
        yield cell
    finally:
        cell.close()


def placement(cell, dx, dy, turn_deg) -> Placement:
    return Placement(0.5 + dx, 0.0 + dy, cell.demonstrated_yaw + math.radians(turn_deg))


@pytest.mark.parametrize("move", MOVES, ids=[f"{dx:+.2f},{dy:+.2f},{t:+.0f}deg" for dx, dy, t in MOVES])
def test_the_smart_replay_puts_the_moved_object_in_the_bin_where_cartesian_misses(cell, move):
    demonstration_id, pick_id, _ = cell.demo
    spot = placement(cell, *move)
    cartesian = run_trial(cell, OBJECT, demonstration_id, pick_id, spot, "cartesian")
    smart = run_trial(cell, OBJECT, demonstration_id, pick_id, spot, "smart")

    assert not cartesian["success"] and cartesian["pick_controller"] == "cartesian"
    assert smart["success"], smart
    assert smart["pick_controller"] == "smart_grasp" and smart["servo_status"] == "converged"
    assert 0 < smart["search_and_grasp_s"] < 8 and smart["servo_iterations"] >= 2


def _at_hover_with_the_object_moved(cell):
    demonstration_id, pick_id, hover = cell.demo
    robot = cell.robot
    robot.open_gripper()
    robot.home()
    robot.set_object_pose(OBJECT, (0.55, -0.04), yaw=2.0)
    robot.wait(0.3)
    assert robot.move_to_pose(hover).completed
    return pick_id, hover


def _steps(cell, pick_id, hover) -> list[StepTarget]:
    s = cell.robot.get_state()
    hover_step = StepTarget(0, "move", hover.position, hover.orientation, s.joint_positions)
    with cell.database.read_session() as session:
        from server.db.models import Step

        pick = session.get(Step, pick_id)
        pick_step = StepTarget(1, "pick", tuple(pick.ee_position), tuple(pick.ee_orientation),
                               tuple(pick.joint_positions), step_id=pick_id)
    return [hover_step, pick_step]


def test_stop_mid_servo_ends_the_step_and_leaves_the_arm_still(cell):
    pick_id, hover = _at_hover_with_the_object_moved(cell)
    steps = _steps(cell, pick_id, hover)
    controller = cell.replays.engine.registry.get("smart_grasp")
    iterations = []
    context = StepContext(robot=cell.robot, step=steps[1], steps=steps, emit=iterations.append)
    results = []
    thread = threading.Thread(target=lambda: results.append(controller.execute(context)))
    thread.start()
    deadline = time.monotonic() + 60
    while len(iterations) < 2 and time.monotonic() < deadline:
        time.sleep(0.005)
    assert len(iterations) >= 2 and iterations[0]["type"] == "smart_grasp"
    context.cancel.set()
    cell.robot.stop()
    thread.join(30)

    assert results and results[0].outcome is Outcome.CANCELLED
    cell.robot.wait(0.3)
    before = cell.robot.get_state()
    cell.robot.wait(0.5)
    after = cell.robot.get_state()
    assert not after.moving
    assert np.abs(np.subtract(after.joint_positions, before.joint_positions)).max() < 1e-3
    assert after.gripper_width > 0.07  # it never closed


def test_a_pick_step_without_a_model_falls_back_to_cartesian_and_says_so(cell):
    pick_id, hover = _at_hover_with_the_object_moved(cell)
    steps = _steps(cell, pick_id, hover)
    controller = default_registry().get("smart_grasp")  # no model source: no models
    result = controller.execute(StepContext(robot=cell.robot, step=steps[1], steps=steps))
    assert result.controller == "cartesian"
    assert result.details["fallback_from"] == "smart_grasp"
    # numbered as the operator's step list numbers it, from 1 (not by its database id)
    assert f"pick step {steps[1].index + 1} has no trained model" in result.details["fallback_reason"]


@pytest.mark.long
def test_in_real_time_under_a_cpu_hog_the_servo_still_converges_and_reports_its_loop_rate(cell):
    """Three processes spin on the two cores while the servo runs on a real-time simulator: each
    iteration's frame and network take longer, which may cost the servo speed but not success
    (its budget is iterations, not robot time that the computing used up)."""
    demonstration_id, pick_id, hover = cell.demo
    robot = SimPanda(SimPandaConfig(realtime=True, scene_preset="empty"))
    robot.connect()
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(3)]
    try:
        robot.add_object(OBJECT, name=OBJECT, position=(0.53, -0.03), yaw=cell.demonstrated_yaw + 0.6)
        robot.wait(0.5)
        assert robot.move_to_pose(hover).completed
        steps = _steps(cell, pick_id, hover)
        controller = cell.replays.engine.registry.get("smart_grasp")
        result = controller.execute(StepContext(robot=robot, step=steps[1], steps=steps))
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
        robot.disconnect()
    servo = result.details["servo"]
    assert servo["status"] == "converged", servo
    assert result.outcome is Outcome.SUCCEEDED and result.holding_object == OBJECT
    assert 0 < servo["loop_hz"] <= 1 / controller.config.period_s + 1e-6 and servo["compute_ms"] > 0


def test_the_live_view_shows_the_last_servo_iteration(cell):
    controller = cell.replays.engine.registry.get("smart_grasp")
    live = controller.live
    assert live.rgb is not None and live.q_map.shape == (23, 33)
    assert live.details["q"] > controller.config.min_quality


# -- pieces --------------------------------------------------------------------------------------


def test_the_bezier_speed_profile_starts_brisk_and_saturates_smoothly():
    assert bezier_speed(0.0) == 0.0 and bezier_speed(1.0) == pytest.approx(1.0) and bezier_speed(3.0) == 1.0
    values = [bezier_speed(u) for u in np.linspace(0, 1, 50)]
    assert all(b > a for a, b in zip(values, values[1:], strict=False))
    assert bezier_speed(0.01) / 0.01 == pytest.approx(1.8, rel=0.05)
    assert (bezier_speed(1.0) - bezier_speed(0.99)) / 0.01 < 0.05


def test_the_relative_motion_is_the_demonstrated_one_in_the_end_effector_frame():
    down = (1.0, 0.0, 0.0, 0.0)
    hover, target = Pose((0.5, 0.0, 0.3), down), Pose((0.5, 0.0, 0.05), down)
    same = relative_target(hover, target, hover)
    assert np.allclose(same.position, target.position) and np.allclose(np.abs(same.orientation), down)
    # from a hover turned 90 deg about the vertical and moved, the approach still goes straight down
    turned = Pose((0.6, 0.1, 0.3), (math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0))
    moved = relative_target(hover, target, turned)
    assert np.allclose(moved.position, (0.6, 0.1, 0.05), atol=1e-9)
    assert np.allclose(np.abs(moved.orientation), np.abs(turned.orientation), atol=1e-9)


def test_a_servo_that_loses_the_object_fails(cell):
    pick_id, hover = _at_hover_with_the_object_moved(cell)
    steps = _steps(cell, pick_id, hover)
    cell.robot.set_object_pose(OBJECT, (0.2, 0.45), yaw=0.0)  # far out of view
    cell.robot.wait(0.3)
    model = cell.replays.engine.registry.get("smart_grasp").models(pick_id)
    controller = SmartGraspController(lambda step_id: model, ServoConfig(min_quality=0.9))
    result = controller.execute(StepContext(robot=cell.robot, step=steps[1], steps=steps))
    assert result.outcome is Outcome.FAILED and "not in view" in result.error
    assert isinstance(model, GraspModel) and not in_bin(cell.robot, OBJECT)


def test_an_e_stop_mid_servo_ends_the_replay_and_the_servo_with_it(cell):
    demonstration_id, pick_id, _ = cell.demo
    robot, controller = cell.robot, cell.replays.engine.registry.get("smart_grasp")
    robot.open_gripper()
    robot.home()
    robot.set_object_pose(OBJECT, (0.55, -0.04), yaw=2.0)
    robot.wait(0.3)
    controller.live = type(controller.live)()  # forget earlier servos
    cell.replays.start(demonstration_id)
    deadline = time.monotonic() + 60
    while controller.live.details.get("iteration", 0) < 2 and time.monotonic() < deadline:
        time.sleep(0.005)
    assert controller.live.details.get("iteration", 0) >= 2, "the servo did not start"
    try:
        cell.service.estop()
        run = cell.replays.engine.wait(timeout=30)
        assert run.status.value == "stopped"
        iterations = controller.live.details["iteration"]
        robot.wait(0.5)
        before = robot.get_state()
        robot.wait(0.5)
        after = robot.get_state()
        assert controller.live.details["iteration"] == iterations  # the servo loop ended
        assert np.abs(np.subtract(after.joint_positions, before.joint_positions)).max() < 1e-3
        assert after.gripper_width > 0.07
    finally:
        cell.service.clear_estop()


@pytest.mark.parametrize("turn_deg", [30.0, 100.0, -150.0, 170.0])
def test_the_turn_search_reads_how_far_the_object_lies_turned_all_the_way_round(cell, turn_deg):
    # the network alone reads +-45 deg at most; turning its window in software reads any turn
    _, pick_id, hover = cell.demo
    robot = cell.robot
    robot.open_gripper()
    robot.home()
    robot.set_object_pose(OBJECT, (0.52, 0.03), yaw=cell.demonstrated_yaw + math.radians(turn_deg))
    robot.wait(0.3)
    assert robot.move_to_pose(hover).completed
    rgb = robot.capture_frame(include_depth=False).rgb
    model = cell.replays.engine.registry.get("smart_grasp").models(pick_id).model
    reading, _, _ = read_frame(model, rgb)
    candidates = turn_candidates(model, rgb, reading.x, reading.y)
    # the duck has no symmetry: one candidate, the end effector's turn about its (downward)
    # approach axis that follows the object's turn about the vertical
    assert len(candidates) == 1
    assert abs(wrap_angle(candidates[0] + math.radians(turn_deg))) < 0.2


def test_the_plan_turns_the_short_way_round_where_the_wrist_has_room():
    plan = plan_turn([1.0], wrist=0.0, turned=0.3, margin=0.15)
    assert plan.turn == pytest.approx(1.3) and not plan.mirrored  # relative to the servo's start
    # the long way round when the short one runs into the wrist's limit
    plan = plan_turn([-2.5], wrist=-1.2, turned=0.0, margin=0.15)
    assert plan.turn == pytest.approx(-2.5 + math.pi) and plan.mirrored  # half a turn less, mirrored
    plan = plan_turn([-2.5], wrist=-1.2, turned=0.0, margin=0.15, mirror_penalty=10.0)
    assert plan.turn == pytest.approx(-2.5 + 2 * math.pi) and not plan.mirrored
    assert abs(-1.2 + plan.turn) <= WRIST_LIMIT
    # nothing the wrist can do
    assert plan_turn([], wrist=0.0, turned=0.0, margin=0.15) is None


def test_the_turn_about_the_approach_axis_is_measured_in_the_end_effector_frame():
    down = np.array([1.0, 0.0, 0.0, 0.0])  # gripper pointing down
    for angle in (0.4, -1.2, 3.0):
        about_z = np.array([0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)])
        x, y, z, w = down
        bx, by, bz, bw = about_z  # down * about_z: a turn about the end effector's own z axis
        turned = (w * bx + x * bw + y * bz - z * by, w * by - x * bz + y * bw + z * bx,
                  w * bz + x * by - y * bx + z * bw, w * bw - x * bx - y * by - z * bz)
        assert turned_about_approach(down, turned) == pytest.approx(angle, abs=1e-9)


def test_a_saturated_plateau_is_located_at_its_centre():
    q = np.zeros((9, 9))
    q[3:6, 4:7] = 1.0  # saturated over 3 x 3 cells centred on (4, 5)
    q[4, 3] = 0.7      # and leaning a little to the left
    row, col = plateau_centre(q, 3, 6)  # the arg-max may land on any plateau cell
    assert row == pytest.approx(4.0) and 4.8 < col < 5.0


def test_of_two_look_alikes_in_view_the_servo_picks_the_one_that_reads_as_the_object(cell):
    # a heat map high at two places: the higher a patch of bare table, whose turned windows all
    # read the same (no consistent turn), the other the duck
    _, pick_id, hover = cell.demo
    robot = cell.robot
    robot.open_gripper()
    robot.home()
    robot.set_object_pose(OBJECT, (0.52, 0.03), yaw=cell.demonstrated_yaw + 1.0)
    robot.wait(0.3)
    assert robot.move_to_pose(hover).completed
    rgb = robot.capture_frame(include_depth=False).rgb
    model = cell.replays.engine.registry.get("smart_grasp").models(pick_id).model
    duck, q_map, _ = read_frame(model, rgb)
    bare = (0, 0) if duck.row > 11 else (22, 0)
    looks_alike = q_map.copy()
    looks_alike[bare], looks_alike[duck.row, duck.col] = 1.0, 0.99
    x, y, candidates = find_object(model, rgb, looks_alike)
    assert math.hypot(x - duck.x, y - duck.y) < 16 and candidates
    assert find_object(model, rgb, np.zeros_like(q_map)) is None
