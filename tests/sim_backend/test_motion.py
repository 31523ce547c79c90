"""Joint, Cartesian and velocity motion of the simulated Panda, with real physics."""

import math
import threading

import numpy as np
import pytest

from sim_backend.kinematics import READY_POSE
from sim_backend.robot import GripperResult, MotionRefused, MotionStatus, Pose, RobotBusy
from sim_backend.sim_panda import SimPanda, SimPandaConfig, top_down_orientation
from sim_backend.trajectories import quaternion_angle

CARTESIAN_TARGETS = [
    Pose((0.5, 0.1, 0.3), top_down_orientation(0.3)),
    Pose((0.45, -0.25, 0.08), top_down_orientation(-1.0)),
    Pose((0.65, 0.2, 0.15), top_down_orientation(1.2)),
    Pose((0.35, 0.0, 0.5), top_down_orientation(0.0)),
]


def distance_to_segment(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip((points - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * ab), axis=1)


@pytest.mark.parametrize("target", CARTESIAN_TARGETS, ids=lambda p: f"{p.position}")
def test_cartesian_move_reaches_target_within_1mm_and_half_a_degree(robot, target):
    result = robot.move_to_pose(target)
    assert result.status is MotionStatus.COMPLETED
    reached = robot.get_state().ee_pose
    assert np.linalg.norm(np.subtract(reached.position, target.position)) < 0.001
    assert math.degrees(quaternion_angle(reached.orientation, target.orientation)) < 0.5


def test_cartesian_move_stays_within_2mm_of_the_straight_line(robot):
    start = np.array(robot.get_state().ee_pose.position)
    goal = np.array([0.6, -0.2, 0.12])
    robot.move_to_pose(Pose(tuple(goal), top_down_orientation(0.8)))
    path = np.array([pos for _, pos in robot.last_motion_path()])
    assert len(path) > 50
    assert np.linalg.norm(path[-1] - goal) < 0.002
    assert distance_to_segment(path, start, goal).max() < 0.002


def test_joint_move_does_not_follow_the_cartesian_line(robot):
    """A joint-space move between the same poses bows away from the straight line."""
    start = np.array(robot.get_state().ee_pose.position)
    q_goal = robot.plan_cartesian(Pose((0.6, -0.3, 0.12), top_down_orientation(0.8)))[0][-1]
    robot.move_to_joints(q_goal)
    path = np.array([pos for _, pos in robot.last_motion_path()])
    assert distance_to_segment(path, start, path[-1]).max() > 0.005


def test_joint_move_reaches_target_within_a_thousandth_of_a_radian(robot):
    target = READY_POSE + np.array([0.4, 0.2, -0.3, 0.4, 0.3, -0.2, -0.6])
    result = robot.move_to_joints(target)
    assert result.status is MotionStatus.COMPLETED
    assert np.max(np.abs(np.array(robot.get_state().joint_positions) - target)) < 0.001


def test_joint_move_respects_velocity_limits_when_slowed_down(robot):
    target = READY_POSE + np.array([1.0, 0, 0, 0, 0, 0, 0])
    fast = robot.move_to_joints(target).duration
    slow = robot.move_to_joints(READY_POSE, speed=0.25).duration
    # Joint 1 moves 1 rad at 2.175 rad/s at full speed: no faster than ~0.46 s.
    assert fast > 1.0 / 2.175
    assert slow > 3 * fast


@pytest.mark.parametrize(
    "pose, reason",
    [
        (Pose((0.5, 0.0, -0.05), top_down_orientation(0)), "workspace"),
        (Pose((1.2, 0.0, 0.3), top_down_orientation(0)), "workspace"),
        (Pose((0.84, 0.6, 0.05), top_down_orientation(0)), "reach"),
        (Pose((0.5, 0.0, float("nan")), top_down_orientation(0)), "NaN"),
        (Pose((0.5, 0.0, 0.3), (0.0, 0.0, 0.0, 0.0)), "zero length"),
    ],
)
def test_refused_cartesian_motion_leaves_the_robot_where_it_was(robot, pose, reason):
    before = np.array(robot.get_state().joint_positions)
    with pytest.raises(MotionRefused, match=reason):
        robot.move_to_pose(pose)
    robot.wait(0.2)
    after = np.array(robot.get_state().joint_positions)
    assert np.max(np.abs(after - before)) < 1e-4


def test_line_that_leaves_the_reachable_space_midway_is_refused_before_moving(robot):
    """Both ends are reachable, but the straight line between them passes under the table."""
    robot.move_to_pose(Pose((0.3, 0.3, 0.05), top_down_orientation(0)))
    before = np.array(robot.get_state().joint_positions)
    with pytest.raises(MotionRefused):
        robot.move_to_pose(Pose((0.3, -0.3, 0.05), top_down_orientation(math.pi)))
    assert np.max(np.abs(np.array(robot.get_state().joint_positions) - before)) < 1e-4


@pytest.mark.parametrize(
    "joints, message",
    [
        (list(READY_POSE[:6]) + [3.2], "joint 7"),
        (list(READY_POSE[:6]), "7 values"),
        ([0.0, 0.0, 0.0, -0.1, 0.0, 0.0, 0.0], "workspace"),
    ],
)
def test_refused_joint_motion_leaves_the_robot_where_it_was(robot, joints, message):
    before = np.array(robot.get_state().joint_positions)
    with pytest.raises(MotionRefused, match=message):
        robot.move_to_joints(joints)
    assert np.max(np.abs(np.array(robot.get_state().joint_positions) - before)) < 1e-4


@pytest.fixture(scope="module")
def realtime_robot():
    """A robot on the wall clock, for tests that interrupt a motion from another thread."""
    robot = SimPanda(SimPandaConfig(realtime=True, scene_preset="empty"))
    robot.connect()
    try:
        yield robot
    finally:
        robot.disconnect()


def test_second_motion_while_one_runs_is_refused_as_busy(realtime_robot):
    robot = realtime_robot
    thread = threading.Thread(target=robot.move_to_pose,
                              args=(Pose((0.6, 0.3, 0.1), top_down_orientation(1.0)), 0.2))
    thread.start()
    try:
        assert _wait_for(lambda: robot.is_moving)
        with pytest.raises(RobotBusy):
            robot.move_to_joints(READY_POSE)
        with pytest.raises(RobotBusy):
            robot.close_gripper()
    finally:
        robot.stop()
        thread.join(10)


def test_stop_halts_a_running_motion_within_a_tenth_of_a_second(realtime_robot):
    robot = realtime_robot
    robot.home()
    results = []
    target = READY_POSE + np.array([-0.9, 0, 0, 0, 0, 0, 0])
    thread = threading.Thread(target=lambda: results.append(robot.move_to_joints(target)))
    thread.start()
    assert _wait_for(lambda: robot.is_moving)
    robot.wait(0.3)  # well into the motion, joint 1 at speed
    robot.stop()
    thread.join(10)
    assert results[0].status is MotionStatus.STOPPED
    stopped_at = robot.get_state()
    robot.wait(0.1)
    q_then = np.array(stopped_at.joint_positions)
    q_later = np.array(robot.get_state().joint_positions)
    # Moving at about 2 rad/s when stopped: halted to a near standstill within 0.1 s.
    assert np.max(np.abs(q_later - q_then)) < 0.02
    assert abs(q_then[0] - target[0]) > 0.3  # it really was interrupted


def test_velocity_command_moves_the_end_effector_and_the_watchdog_stops_it(robot):
    robot.move_to_pose(Pose((0.5, 0.0, 0.3), top_down_orientation(0.0)))
    start = np.array(robot.get_state().ee_pose.position)
    robot.set_ee_velocity((0.05, -0.02, 0.0), 0.0, frame="base", duration=0.5)
    robot.wait(1.0)
    assert robot.wait_until_idle(5)
    moved = np.array(robot.get_state().ee_pose.position) - start
    # 0.5 s at (5, -2) cm/s, plus the acceleration ramps: about 2.5 and 1 cm.
    assert moved[0] == pytest.approx(0.025, abs=0.004)
    assert moved[1] == pytest.approx(-0.010, abs=0.004)
    assert abs(moved[2]) < 0.002


def test_tool_frame_velocity_turns_about_the_approach_axis(robot):
    robot.move_to_pose(Pose((0.5, 0.0, 0.3), top_down_orientation(0.0)))
    before = robot.get_state().ee_pose
    robot.set_ee_velocity((0.0, 0.0, 0.0), 0.5, frame="tool", duration=0.6)
    robot.wait(1.0)
    robot.wait_until_idle(5)
    after = robot.get_state().ee_pose
    assert np.linalg.norm(np.subtract(after.position, before.position)) < 0.002
    assert quaternion_angle(after.orientation, before.orientation) == pytest.approx(0.3, abs=0.06)
    # Still pointing straight down: the rotation was about the approach axis only.
    z_axis = _rotation(after.orientation)[:, 2]
    assert z_axis[2] < -0.999


def test_velocity_commands_stop_at_the_workspace_boundary(robot):
    robot.move_to_pose(Pose((0.5, 0.0, 0.05), top_down_orientation(0.0)))
    for _ in range(10):
        robot.set_ee_velocity((0.0, 0.0, -0.1), 0.0, duration=0.2)
        robot.wait(0.1)
    robot.wait_until_idle(5)
    z = robot.get_state().ee_pose.position[2]
    assert z == pytest.approx(robot.config.workspace.lower[2], abs=0.002)


@pytest.mark.parametrize("kwargs, message", [
    ({"linear": (1.0, 0, 0)}, "exceeds"),
    ({"linear": (0, float("inf"), 0)}, "NaN or infinity"),
    ({"linear": (0, 0, 0), "frame": "world"}, "frame"),
])
def test_invalid_velocity_commands_are_refused(robot, kwargs, message):
    with pytest.raises(MotionRefused, match=message):
        robot.set_ee_velocity(**kwargs)
    assert not robot.is_moving


def _rotation(quat):
    import pybullet as p

    return np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)


def _wait_for(predicate, timeout=5.0) -> bool:
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.001)
    return False


def test_stop_during_planning_cancels_the_motion_before_it_starts(robot):
    """stop() while a Cartesian line is still being planned: the motion never starts."""
    import time

    results = []
    start_q = np.array(robot.get_state().joint_positions)
    thread = threading.Thread(target=lambda: results.append(
        robot.move_to_pose(Pose((0.6, 0.3, 0.1), top_down_orientation(1.0)))))
    thread.start()
    time.sleep(0.01)  # planning 60-odd IK waypoints takes ~100 ms
    robot.stop()
    thread.join(10)
    assert results[0].status is MotionStatus.STOPPED
    robot.wait(0.2)
    assert np.max(np.abs(np.array(robot.get_state().joint_positions) - start_q)) < 1e-3


def test_queries_answer_promptly_while_a_motion_runs_flat_out(robot):
    """In benchmark mode the physics thread must still let callers' queries through (without
    yielding the GIL each step, a query waited up to a second)."""
    import time

    thread = threading.Thread(target=robot.move_to_pose,
                              args=(Pose((0.6, 0.25, 0.1), top_down_orientation(1.0)), 0.05))
    thread.start()
    try:
        latencies = []
        while thread.is_alive():
            t0 = time.perf_counter()
            robot.get_state()
            latencies.append(time.perf_counter() - t0)
        assert len(latencies) > 500
        assert max(latencies) < 0.4
    finally:
        robot.stop()
        thread.join(10)


def test_connect_with_an_unknown_preset_fails_cleanly():
    from sim_backend.robot import UnknownObject

    broken = SimPanda(SimPandaConfig(realtime=False, scene_preset="nonexistent"))
    with pytest.raises(UnknownObject):
        broken.connect()
    assert not broken.connected


def test_a_stopped_gripper_motion_still_reports_its_width(realtime_robot):
    """An e-stop during a pick's gripper motion: the replay reads the width it was left at."""
    robot = realtime_robot
    robot.open_gripper()
    results = []
    thread = threading.Thread(target=lambda: results.append(robot.close_gripper()))
    thread.start()
    assert _wait_for(lambda: robot.is_moving)
    robot.wait(0.1)
    robot.stop()
    thread.join(10)
    result = results[0]
    assert result.status is MotionStatus.STOPPED and isinstance(result, GripperResult)
    assert 0.0 < result.width < 0.078
    assert result.width == pytest.approx(robot.get_state().gripper_width, abs=1e-3)
