"""The Smart grasp controller beyond the bench's placements: a round object, which has no
orientation to align to, and an elongated one turned far and lying near the edge of the view,
where the perspective changes it and the network is least sure of it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from server.bench.grasp import DEMONSTRATED_AT, Placement, Workcell, metres_per_pixel, run_trial
from server.geometry import rotate_vector

pytestmark = [pytest.mark.long, pytest.mark.timeout(900)]


def _trained_cell(tmp_path_factory, name: str) -> Workcell:
    cell = Workcell.open(tmp_path_factory.mktemp(name))
    cell.robot.add_object(name, name=name, position=DEMONSTRATED_AT, yaw=0.0)
    cell.robot.wait(0.5)
    cell.demonstrated_yaw = cell.robot.get_object(name).yaw
    demonstration_id, pick_id, hover = cell.demonstrate(name)
    training = cell.train(pick_id, {"iterations": 500, "checkpoint_every": 100})
    assert training["status"] == "succeeded", training
    cell.demo = (demonstration_id, pick_id, hover)
    return cell


@pytest.fixture(scope="module")
def spool(tmp_path_factory):
    cell = _trained_cell(tmp_path_factory, "spool")
    yield cell
    cell.close()


@pytest.fixture(scope="module")
def jenga(tmp_path_factory):
    cell = _trained_cell(tmp_path_factory, "jenga")
    yield cell
    cell.close()


@pytest.mark.parametrize("move", [(0.0, 0.0, 0.0), (0.03, -0.04, 70.0)], ids=["demonstrated", "moved"])
def test_a_round_object_is_aligned_in_position_only_and_picked(spool, move):
    demonstration_id, pick_id, _ = spool.demo
    dx, dy, turn = move
    spot = Placement(DEMONSTRATED_AT[0] + dx, DEMONSTRATED_AT[1] + dy, spool.demonstrated_yaw
                     + math.radians(turn))
    trial = run_trial(spool, "spool", demonstration_id, pick_id, spot, "smart")
    assert trial["success"], trial
    assert trial["servo_status"] == "converged" and trial["pick_controller"] == "smart_grasp"
    results = spool.replays.list(demonstration_id)[0][0].results
    assert next(r for r in results if r["action"] == "pick")["details"]["model"]["symmetry"] == 0


def test_an_elongated_object_turned_150_degrees_near_the_edge_of_the_view_is_found(jenga):
    demonstration_id, pick_id, hover = jenga.demo
    # 190 px right of and 120 px below the image centre at the hover pose: image right = EE +y,
    # image down = EE -x (the mount); inside the windows the network scores (64 px + margin)
    scale = metres_per_pixel(jenga.robot)
    quat = np.asarray(hover.orientation)
    at = (np.array(DEMONSTRATED_AT) + (-120 * scale) * rotate_vector(quat, (1.0, 0.0, 0.0))[:2]
          + (190 * scale) * rotate_vector(quat, (0.0, 1.0, 0.0))[:2])
    spot = Placement(float(at[0]), float(at[1]), jenga.demonstrated_yaw + math.radians(150))
    trial = run_trial(jenga, "jenga", demonstration_id, pick_id, spot, "smart")
    assert trial["servo_status"] == "converged", trial
    assert trial["success"], trial
