import math

import pytest

from server.controllers import StepTarget
from sim_backend.robot import Pose
from sim_backend.sim_panda import SimPanda, SimPandaConfig, top_down_orientation


@pytest.fixture(scope="module")
def sim():
    robot = SimPanda(SimPandaConfig(realtime=False, scene_preset="empty", seed=3))
    robot.connect()
    try:
        yield robot
    finally:
        robot.disconnect()


OBJECT = "cube"
OBJECT_AT = (0.5, 0.1, 0.4)  # x, y, yaw


def record(robot, index: int, action: str) -> StepTarget:
    """What the Demonstrator stores for a step: the live robot state."""
    state = robot.get_state()
    return StepTarget(index=index, action=action, ee_position=state.ee_pose.position,
                      ee_orientation=state.ee_pose.orientation, joint_positions=state.joint_positions,
                      gripper_width=state.gripper_width)


def demonstrate_pick_and_place(robot) -> list[StepTarget]:
    """An operator's demonstration: hover over the cube, pick it, hover over the bin, place."""
    info = robot.get_object(OBJECT)
    (x, y, z), yaw = info.top_down_grasp()
    yaw = (yaw + math.pi / 2) % math.pi - math.pi / 2
    down = top_down_orientation(yaw)
    bx, by, _ = robot.bin_center
    steps = []
    robot.move_to_pose(Pose((x, y, z + 0.25), down))
    steps.append(record(robot, 0, "move"))
    robot.move_to_pose(Pose((x, y, z), down))
    steps.append(record(robot, 1, "pick"))
    robot.close_gripper()
    robot.move_to_pose(Pose((x, y, z + 0.25), down))
    robot.move_to_pose(Pose((bx, by, 0.25), top_down_orientation(0.0)))
    steps.append(record(robot, 2, "move"))
    robot.move_to_pose(Pose((bx, by, 0.15), top_down_orientation(0.0)))
    steps.append(record(robot, 3, "place"))
    robot.open_gripper()
    return steps


@pytest.fixture(scope="module")
def demonstration(sim):
    sim.reset_scene("empty")
    sim.add_object(OBJECT, position=OBJECT_AT[:2], yaw=OBJECT_AT[2])
    sim.wait(0.3)
    return demonstrate_pick_and_place(sim)


@pytest.fixture
def robot(sim, demonstration):
    """The workcell as it was before the demonstration."""
    sim.stop()
    sim.open_gripper()
    sim.home()
    sim.set_object_pose(OBJECT, OBJECT_AT[:2], yaw=OBJECT_AT[2])
    sim.wait(0.3)
    return sim


def in_bin(robot, name: str) -> bool:
    c = robot.get_object(name).center
    bx, by, _ = robot.bin_center
    return abs(c[0] - bx) < 0.13 and abs(c[1] - by) < 0.13 and c[2] < 0.08


