"""The depth checks of the approach (server/controllers/depth.py) on frames the simulated Panda
renders: a point's pixel and its depth lifted back land on the same point; every object of the
grasp bench leaves room for the hand at its own demonstrated grasp, and a mug or a duck under a
grasp as low as a jenga block's does not."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from server.bench.grasp import DEFAULT_OBJECTS
from server.controllers.depth import approach_clearance, lift, project
from server.controllers.grasp_servo import ServoConfig
from sim_backend.robot import Pose
from sim_backend.sim_panda import top_down_orientation

HOVER_HEIGHT = 0.25  # how far above its grasp point `cobot bench grasp` demonstrates the hover


@pytest.fixture(scope="module")
def sim(lockstep_sim):
    return lockstep_sim


def hover_over(sim, name: str, at=(0.5, 0.05)) -> tuple[float, np.ndarray]:
    """Hover HOVER_HEIGHT above ``name``'s grasp point: (the grasp point's height, depth frame)."""
    for info in sim.list_objects():
        sim.remove_object(info.name)
    sim.add_object(name, name=name, position=at, yaw=0.4)
    sim.wait(0.3)
    (x, y, z), yaw = sim.get_object(name).top_down_grasp()
    assert sim.move_to_pose(Pose((x, y, z + HOVER_HEIGHT), top_down_orientation(yaw))).completed
    return z, sim.capture_frame(include_depth=True).depth


def test_a_pixel_lifted_with_its_depth_is_the_point_it_shows(sim):
    _, depth = hover_over(sim, "jenga")
    camera = sim.config.camera
    height, width = depth.shape
    for row, col in ((100, 500), (240, 320), (400, 60)):
        point = lift(depth, camera, slice(row, row + 1), slice(col, col + 1))[0]
        x, y, distance = project(point, camera, width, height)
        assert (x, y) == pytest.approx((col, row), abs=1e-6)
        assert distance == pytest.approx(float(depth[row, col]), rel=1e-6)


def test_the_table_lies_where_the_end_effector_frame_says(sim):
    grasp_z, depth = hover_over(sim, "jenga")
    # a corner of the view shows bare table, at z = 0: as far along the approach as the EE is high
    along = lift(depth, sim.config.camera, slice(20, 30), slice(20, 30))[:, 2]
    assert np.median(along) == pytest.approx(grasp_z + HOVER_HEIGHT, abs=0.005)


CONFIG = ServoConfig()


@pytest.mark.parametrize("name", DEFAULT_OBJECTS)
def test_each_object_leaves_room_for_the_hand_at_its_own_grasp(sim, name):
    _, depth = hover_over(sim, name)
    palm, fingers = approach_clearance(depth, sim.config.camera, np.array([0.0, 0.0, HOVER_HEIGHT]))
    assert palm <= CONFIG.max_palm_rise_m - 0.008  # with room to spare
    assert fingers <= CONFIG.max_finger_rise_m


@pytest.mark.parametrize("name", ["mug", "duck"])
def test_a_tall_object_under_a_grasp_as_low_as_a_jenga_blocks_would_take_the_palm(sim, name):
    jenga_z, _ = hover_over(sim, "jenga")
    grasp_z, depth = hover_over(sim, name)
    low = np.array([0.0, 0.0, HOVER_HEIGHT + (grasp_z - jenga_z)])  # fingertips at the jenga's grasp height
    palm, _ = approach_clearance(depth, sim.config.camera, low)
    assert palm > CONFIG.max_palm_rise_m


def test_a_neighbour_where_a_finger_comes_down_blocks_the_fingers(sim):
    _, depth = hover_over(sim, "jenga")
    x, y, _ = sim.get_object("jenga").center
    quat = sim.get_state().ee_pose.orientation
    finger_axis = np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)[:, 1]
    spot = np.array([x, y]) + 0.06 * finger_axis[:2]
    sim.add_object("blob_mauve", name="neighbour", position=tuple(spot), yaw=0.0)
    sim.wait(0.3)
    depth = sim.capture_frame(include_depth=True).depth
    _, fingers = approach_clearance(depth, sim.config.camera, np.array([0.0, 0.0, HOVER_HEIGHT]))
    assert fingers > CONFIG.max_finger_rise_m


def test_a_grasp_point_out_of_view_says_nothing(sim):
    _, depth = hover_over(sim, "jenga")
    assert approach_clearance(depth, sim.config.camera, np.array([0.0, 2.0, HOVER_HEIGHT])) is None
