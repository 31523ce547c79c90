"""The wrist camera: frame format, depth, and what it sees when hovering over an object."""

import numpy as np
import pytest

from sim_backend.robot import Pose
from sim_backend.scene import HELD_OUT_OBJECTS, OBJECT_LIBRARY
from sim_backend.sim_panda import top_down_orientation

BOX = 128  # the operator's blue box at the centre of the image


def hover_over(robot, name: str, height: float = 0.30) -> None:
    info = robot.get_object(name)
    cx, cy, _ = info.center
    robot.move_to_pose(Pose((cx, cy, info.aabb_max[2] + height), top_down_orientation(0.0)))


def object_mask(robot, name: str) -> np.ndarray:
    """Pixels that change when the object is lifted out of the scene."""
    with_object = robot.capture_frame(include_depth=False).rgb.astype(int)
    info = robot.get_object(name)
    robot.set_object_pose(name, (info.pose.position[0], info.pose.position[1], 1.0))
    without = robot.capture_frame(include_depth=False).rgb.astype(int)
    robot.set_object_pose(name, info.pose.position[:2], orientation=info.pose.orientation)
    return np.abs(with_object - without).sum(axis=2) > 30


def test_frame_is_rgb_480x640_with_metric_depth(robot):
    robot.move_to_pose(Pose((0.5, 0.0, 0.30), top_down_orientation(0.0)))
    frame = robot.capture_frame()
    assert frame.rgb.shape == (480, 640, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth.shape == (480, 640) and frame.depth.dtype == np.float32
    # The optical axis crosses the approach axis on the table, 0.30 m below the grasp point;
    # the camera sits 7 cm behind the grasp point and 5 cm to its side.
    expected = np.hypot(0.30 + 0.07, 0.05)
    assert frame.depth[240, 320] == pytest.approx(expected, abs=0.01)
    assert frame.rgb.std() > 5  # an image of something, not a blank


# The held-out set has long objects (a screwdriver, a stapler) whose whole length does not fit the
# network's window, as in the field: only their grasped part does.
@pytest.mark.parametrize("name", [n for n in OBJECT_LIBRARY if n not in HELD_OUT_OBJECTS])
def test_hovering_30cm_above_an_object_puts_it_in_the_central_box(robot, name):
    robot.add_object(name, position=(0.5, 0.05), yaw=0.4)
    robot.wait(0.3)
    hover_over(robot, name)
    mask = object_mask(robot, name)
    ys, xs = np.nonzero(mask)
    assert len(xs) > 400, "the object should be clearly visible"
    h, w = mask.shape
    inside = ((abs(xs - w / 2) <= BOX / 2) & (abs(ys - h / 2) <= BOX / 2)).mean()
    assert inside > 0.99


def test_library_objects_look_distinct(robot):
    """Mean colours of the objects, as seen from the hover pose, differ from one another."""
    colours = {}
    for name in OBJECT_LIBRARY:
        robot.reset_scene("empty")
        robot.add_object(name, position=(0.5, 0.05), yaw=0.0)
        robot.wait(0.2)
        hover_over(robot, name)
        mask = object_mask(robot, name)
        colours[name] = robot.capture_frame(include_depth=False).rgb[mask].mean(axis=0)
    names = list(colours)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert np.linalg.norm(colours[a] - colours[b]) > 20, f"{a} and {b} look alike"


def test_frames_follow_the_robot(robot):
    robot.add_object("cube", position=(0.5, 0.0), yaw=0.0)
    robot.move_to_pose(Pose((0.5, 0.0, 0.35), top_down_orientation(0.0)))
    centred = robot.capture_frame(include_depth=False).rgb
    robot.move_to_pose(Pose((0.5, 0.08, 0.35), top_down_orientation(0.0)))
    shifted = robot.capture_frame(include_depth=False).rgb
    orange = lambda img: (img[:, :, 0] > 180) & (img[:, :, 1] < 170) & (img[:, :, 2] < 90)  # noqa: E731
    x_centred = np.nonzero(orange(centred))[1].mean()
    x_shifted = np.nonzero(orange(shifted))[1].mean()
    # Image right is EE +y, which is base -y at yaw 0: moving the hand to +y moves the cube right.
    assert x_shifted - x_centred > 60
