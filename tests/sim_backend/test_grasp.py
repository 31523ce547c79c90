"""The simulated workcell is graspable: a scripted top-down grasp lifts every library object."""

import math

import pytest

from sim_backend.robot import Pose
from sim_backend.scene import OBJECT_LIBRARY
from sim_backend.sim_panda import top_down_orientation


def fold_gripper_yaw(yaw: float) -> float:
    """The parallel gripper is symmetric under a half turn: use the equivalent yaw in
    [-pi/2, pi/2), which keeps joint 7 inside its limits."""
    return (yaw + math.pi / 2) % math.pi - math.pi / 2


@pytest.mark.parametrize("yaw", [0.0, 1.0, -2.0])
@pytest.mark.parametrize("name", list(OBJECT_LIBRARY))
def test_scripted_top_down_grasp_lifts_the_object_10cm(robot, name, yaw):
    robot.add_object(name, position=(0.5, 0.05), yaw=yaw)
    robot.wait(0.3)
    before = robot.get_object(name)
    (x, y, z), grasp_yaw = before.top_down_grasp()
    orientation = top_down_orientation(fold_gripper_yaw(grasp_yaw))

    robot.move_to_pose(Pose((x, y, z + 0.15), orientation))
    robot.move_to_pose(Pose((x, y, z), orientation), speed=0.5)
    closed = robot.close_gripper()
    assert closed.holding_object == name
    robot.move_to_pose(Pose((x, y, z + 0.10), orientation), speed=0.5)
    robot.wait(0.5)  # held, not just dragged along for a moment

    after = robot.get_object(name)
    assert after.aabb_min[2] - before.aabb_min[2] == pytest.approx(0.10, abs=0.01)
    assert robot.get_state().holding_object == name
    robot.open_gripper()
    robot.wait(0.5)
    assert robot.get_object(name).aabb_min[2] < before.aabb_min[2] + 0.01  # dropped back
    assert robot.get_state().holding_object is None


def test_closing_on_nothing_reports_no_object(robot):
    result = robot.close_gripper()
    assert result.holding_object is None
    assert result.width < 0.002
    opened = robot.open_gripper()
    assert opened.width == pytest.approx(0.08, abs=0.001)
