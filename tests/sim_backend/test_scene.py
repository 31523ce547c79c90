"""Scene editing: objects by library name or URDF path, poses, seeded randomisation, presets."""

import math

import numpy as np
import pybullet_data
import pytest

from sim_backend.robot import MotionRefused, UnknownObject
from sim_backend.scene import OBJECT_LIBRARY, PLACEMENT_REGION, PRESETS, TABLE_TOP


def test_library_has_at_least_eight_objects_that_fit_the_gripper():
    assert len(OBJECT_LIBRARY) >= 8
    assert {"mug", "duck", "lego", "jenga", "cube", "teddy"} <= set(OBJECT_LIBRARY)
    assert sum(spec.urdf.startswith("random_urdfs/") for spec in OBJECT_LIBRARY.values()) >= 3


def test_every_library_object_rests_on_the_table_and_fits_between_the_fingers(robot):
    for name in OBJECT_LIBRARY:
        info = robot.add_object(name, position=(0.5, 0.0), yaw=0.3)
        robot.wait(0.5)
        settled = robot.get_object(name)
        robot.wait(0.5)
        later = robot.get_object(name)
        # At rest: no longer moving, and standing on the table rather than sunk into it.
        assert np.linalg.norm(np.subtract(later.pose.position, settled.pose.position)) < 5e-4, name
        assert settled.aabb_max[2] > TABLE_TOP + 0.01, name
        assert min(settled.size[:2]) < 0.065, name
        # It did not roll away or topple: it rests where it was put.
        assert np.linalg.norm(np.subtract(settled.center[:2], info.center[:2])) < 0.01, name
        assert settled.yaw == pytest.approx(0.3, abs=0.1), name
        robot.remove_object(name)


def test_add_by_urdf_path_and_names_stay_unique(robot):
    path = f"{pybullet_data.getDataPath()}/sphere_small.urdf"
    a = robot.add_object(path, position=(0.45, 0.1))
    b = robot.add_object("sphere_small.urdf", position=(0.55, 0.1))
    assert (a.name, b.name) == ("sphere_small", "sphere_small_2")
    assert {o.name for o in robot.list_objects()} == {"sphere_small", "sphere_small_2"}


def test_set_pose_places_the_object_on_the_table_at_the_given_yaw(robot):
    robot.add_object("cube", position=(0.5, 0.0))
    info = robot.set_object_pose("cube", (0.6, -0.1), yaw=0.7)
    assert info.pose.position[:2] == pytest.approx((0.6, -0.1), abs=1e-6)
    assert info.yaw == pytest.approx(0.7, abs=1e-6)
    assert info.aabb_min[2] == pytest.approx(TABLE_TOP + 0.001, abs=0.002)


def test_randomize_is_reproducible_with_a_seed_and_stays_in_range(robot):
    robot.add_object("lego", position=(0.5, 0.0))
    first = robot.randomize_object("lego", x_range=(0.4, 0.6), y_range=(-0.1, 0.1),
                                   yaw_range=(-2.8, 2.8), seed=42)
    second = robot.randomize_object("lego", x_range=(0.4, 0.6), y_range=(-0.1, 0.1),
                                    yaw_range=(-2.8, 2.8), seed=42)
    assert first.pose.position == pytest.approx(second.pose.position)
    positions = []
    for seed in range(20):
        info = robot.randomize_object("lego", seed=seed)
        x, y, _ = info.pose.position
        assert PLACEMENT_REGION["x"][0] <= x <= PLACEMENT_REGION["x"][1]
        assert PLACEMENT_REGION["y"][0] <= y <= PLACEMENT_REGION["y"][1]
        positions.append((x, y, info.yaw))
    assert len({round(v[0], 6) for v in positions}) == 20  # really random
    assert max(abs(v[2]) for v in positions) > 1.5  # yaws span the circle


def test_reset_to_a_preset(robot):
    objects = robot.reset_scene("default")
    assert [o.name for o in objects] == [kind for kind, *_ in PRESETS["default"]]
    assert robot.reset_scene("empty") == []


@pytest.mark.parametrize(
    "call, error",
    [
        (lambda r: r.add_object("unicorn"), UnknownObject),
        (lambda r: r.add_object("/nonexistent/thing.urdf"), MotionRefused),
        (lambda r: r.remove_object("ghost"), UnknownObject),
        (lambda r: r.set_object_pose("ghost", (0.5, 0.0)), UnknownObject),
        (lambda r: r.reset_scene("party"), UnknownObject),
        (lambda r: r.add_object("cube", position=(math.nan, 0.0)), MotionRefused),
        (lambda r: r.add_object("cube", scale=100.0), MotionRefused),
    ],
)
def test_bad_scene_requests_are_refused_and_change_nothing(robot, call, error):
    robot.add_object("mug", position=(0.5, 0.1))
    robot.wait(0.3)  # placed 1 mm above the table: let it settle
    before = robot.list_objects()
    with pytest.raises(error):
        call(robot)
    after = robot.list_objects()
    assert [o.name for o in after] == [o.name for o in before]
    assert after[0].pose.position == pytest.approx(before[0].pose.position, abs=1e-4)


def test_invalid_randomize_range_is_refused(robot):
    robot.add_object("cube", position=(0.5, 0.0))
    with pytest.raises(MotionRefused, match="low <= high"):
        robot.randomize_object("cube", x_range=(0.6, 0.4))
