"""Robot state and motion endpoints: /api/health, /api/robot/*."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from server.geometry import rotation_matrix
from sim_backend.kinematics import READY_POSE
from sim_backend.sim_panda import top_down_orientation

pytestmark = pytest.mark.usefixtures("ready_robot")

MM = 1e-3
JSON = {"content-type": "application/json"}
# A joint move at the slowest speed allowed, which lasts long in simulated time (and so long in
# wall time even with the simulator stepping as fast as it can): surely still running when the
# next requests come.
SLOW_TARGET = [0.8, *READY_POSE[1:].tolist()]
SLOW_MOVE = {"positions": SLOW_TARGET, "speed": 0.001}  # the slowest allowed
# One that visibly moves within seconds and lasts about 25 simulated minutes: a turn of the
# wrist (joint 7) from 0.785 to -2.5 rad.
WRIST = 6
STOPPABLE_TARGET = [*READY_POSE[:WRIST].tolist(), -2.5]
STOPPABLE_MOVE = {"positions": STOPPABLE_TARGET, "speed": 0.001}


def state(client) -> dict:
    response = client.get("/api/robot/state")
    assert response.status_code == 200
    return response.json()


def ee_position(client) -> np.ndarray:
    return np.array(state(client)["ee_pose"]["position"])


def joints(client) -> np.ndarray:
    return np.array(state(client)["joint_positions"])


def heading(quaternion) -> float:
    """Angle of the end effector's x axis in the base xy plane."""
    x_axis = rotation_matrix(quaternion)[:, 0]
    return math.atan2(x_axis[1], x_axis[0])


def angle_difference(a: float, b: float) -> float:
    return (a - b + math.pi) % (2 * math.pi) - math.pi


def start_slow_motion(client, move: dict = SLOW_MOVE) -> dict:
    """Start ``move`` without waiting for it."""
    response = client.post("/api/robot/move/joints", json={**move, "wait": False})
    assert response.status_code == 202, response.text
    return response.json()


# -- state and health -----------------------------------------------------------------------


def test_health_reports_connected_robot_and_advancing_sim_time(client):
    first = client.get("/api/health").json()
    time.sleep(0.05)
    second = client.get("/api/health").json()
    assert first["status"] == "ok" and first["robot_connected"] is True
    assert second["sim_time"] > first["sim_time"] > 0


def test_state_reports_ready_pose_open_gripper_and_top_down_orientation(client):
    s = state(client)
    np.testing.assert_allclose(s["joint_positions"], READY_POSE, atol=2e-3)
    assert s["gripper_width"] == pytest.approx(0.08, abs=2e-3)
    assert s["moving"] is False and s["holding_object"] is None
    q = np.array(s["ee_pose"]["orientation"])
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-6)
    roll, pitch, _ = s["ee_pose"]["rpy"]
    assert abs(abs(roll) - math.pi) < 0.01 and abs(pitch) < 0.01  # gripper pointing down
    assert rotation_matrix(q)[2, 2] == pytest.approx(-1.0, abs=1e-4)


# -- jog ------------------------------------------------------------------------------------


def test_jog_in_base_frame_moves_the_ee_by_the_delta_within_1mm(client):
    before = ee_position(client)
    response = client.post("/api/robot/jog", json={"dx": 0.05, "dy": -0.03, "dz": -0.04})
    assert response.status_code == 200, response.text
    assert response.json()["status"] == "completed"
    after = ee_position(client)
    np.testing.assert_allclose(after - before, [0.05, -0.03, -0.04], atol=MM)
    np.testing.assert_allclose(response.json()["state"]["ee_pose"]["position"], after, atol=MM)


def test_jog_in_tool_frame_moves_along_the_approach_axis(client):
    before = ee_position(client)
    # The gripper points down, so +z of the tool is -z of the base.
    response = client.post("/api/robot/jog", json={"dz": 0.05, "frame": "tool"})
    assert response.status_code == 200, response.text
    np.testing.assert_allclose(ee_position(client) - before, [0.0, 0.0, -0.05], atol=MM)


@pytest.mark.parametrize("frame, turn", [("base", 1.0), ("tool", -1.0)])
def test_jog_dyaw_turns_about_the_vertical_keeping_position(client, frame, turn):
    before = state(client)["ee_pose"]
    response = client.post("/api/robot/jog", json={"dyaw": 0.3, "frame": frame})
    assert response.status_code == 200, response.text
    after = state(client)["ee_pose"]
    # About the base's vertical the heading grows; about the downward approach axis it shrinks.
    assert angle_difference(heading(after["orientation"]), heading(before["orientation"])) == \
        pytest.approx(turn * 0.3, abs=0.005)
    assert rotation_matrix(after["orientation"])[2, 2] == pytest.approx(-1.0, abs=1e-3)
    np.testing.assert_allclose(after["position"], before["position"], atol=MM)


@pytest.mark.parametrize("body, field", [({"dx": 0.2}, "dx"), ({"dz": -0.11}, "dz"),
                                         ({"dyaw": 0.6}, "dyaw"), ({"speed": 0}, "speed"),
                                         ({"speed": 1.5}, "speed"), ({"frame": "world"}, "frame")])
def test_jog_out_of_range_is_422_naming_the_field_and_robot_stays(client, body, field):
    before = joints(client)
    response = client.post("/api/robot/jog", json=body)
    assert response.status_code == 422
    assert field in response.json()["detail"]
    np.testing.assert_allclose(joints(client), before, atol=1e-4)


@pytest.mark.parametrize("speed", [1e-9, 1e-161, 5e-324, 0.0009])
def test_a_speed_below_the_minimum_is_422_everywhere_and_nothing_moves(client, speed):
    """Near zero a 1 cm jog ran for ever (1e-9), or divided by zero and said "stopped" (1e-161)."""
    from sim_backend.robot import MIN_SPEED, MotionRefused, validate_speed

    before = joints(client)
    for path, body in (("/api/robot/jog", {"dx": 0.01}),
                       ("/api/robot/move/pose", {"position": [0.45, 0.0, 0.3]}),
                       ("/api/robot/move/joints", {"positions": SLOW_TARGET}), ("/api/robot/home", {})):
        response = client.post(path, json={**body, "speed": speed})
        assert response.status_code == 422, (path, response.text)
        assert "speed" in response.json()["detail"] and "0.001" in response.json()["detail"]
    demo = client.post("/api/demonstrations", json={"name": "too slow"}).json()
    assert client.post(f"/api/demonstrations/{demo['id']}/replay", json={"speed": speed}).status_code == 422
    np.testing.assert_allclose(joints(client), before, atol=1e-4)
    with pytest.raises(MotionRefused, match="speed must be in"):
        validate_speed(speed)  # the robot layer refuses it too
    assert validate_speed(MIN_SPEED) == MIN_SPEED


@pytest.mark.parametrize("path, raw, field", [
    ("/api/robot/jog", '{"dx": NaN}', "dx"),
    ("/api/robot/jog", '{"dyaw": Infinity}', "dyaw"),
    ("/api/robot/move/pose", '{"position": [0.4, NaN, 0.3]}', "position.1"),
    ("/api/robot/move/joints", '{"positions": [0, -0.785, 0, NaN, 0, 1.571, 0.785]}', "positions.3"),
    ("/api/robot/move/joints", '{"positions": [0, -0.785, 0, -2.356, 0, 1.571, 0.785], "speed": -Infinity}',
     "speed"),
])
def test_nan_or_infinity_is_422_naming_the_field(client, path, raw, field):
    response = client.post(path, content=raw, headers=JSON)
    assert response.status_code == 422
    body = response.json()
    assert field in body["detail"] and "finite" in body["detail"]
    assert any(".".join(map(str, e["loc"])).endswith(field) for e in body["errors"])


def test_unknown_field_is_rejected_instead_of_ignored(client):
    response = client.post("/api/robot/jog", json={"d_x": 0.05})
    assert response.status_code == 422
    assert "d_x" in response.json()["detail"]


# -- move -----------------------------------------------------------------------------------


def test_move_pose_without_orientation_keeps_the_current_one(client):
    before = state(client)["ee_pose"]
    target = [0.45, 0.1, 0.3]
    response = client.post("/api/robot/move/pose", json={"position": target})
    assert response.status_code == 200, response.text
    after = state(client)["ee_pose"]
    np.testing.assert_allclose(after["position"], target, atol=MM)
    assert abs(np.dot(after["orientation"], before["orientation"])) > 1 - 1e-5


def test_move_pose_reaches_a_given_orientation(client):
    target = list(top_down_orientation(0.5))
    response = client.post("/api/robot/move/pose", json={"position": [0.5, 0.0, 0.25],
                                                          "orientation": target, "speed": 1.0})
    assert response.status_code == 200, response.text
    after = state(client)["ee_pose"]
    np.testing.assert_allclose(after["position"], [0.5, 0.0, 0.25], atol=MM)
    assert abs(np.dot(after["orientation"], target)) > 1 - 1e-5


@pytest.mark.parametrize("position, words", [([0.85, 0.6, 0.1], "reach"),
                                             ([0.5, 0.0, -0.2], "workspace")])
def test_unreachable_pose_is_422_and_the_robot_does_not_move(client, position, words):
    before = joints(client)
    response = client.post("/api/robot/move/pose", json={"position": position})
    assert response.status_code == 422
    assert words in response.json()["detail"]
    np.testing.assert_allclose(joints(client), before, atol=1e-4)


def test_zero_quaternion_is_422(client):
    response = client.post("/api/robot/move/pose", json={"position": [0.4, 0, 0.3],
                                                          "orientation": [0, 0, 0, 0]})
    assert response.status_code == 422 and "orientation" in response.json()["detail"]


def test_move_joints_reaches_the_target(client):
    target = READY_POSE.copy()
    target[0], target[3] = 0.3, -2.0
    response = client.post("/api/robot/move/joints", json={"positions": target.tolist()})
    assert response.status_code == 200, response.text
    assert response.json()["status"] == "completed" and response.json()["kind"] == "joints"
    np.testing.assert_allclose(joints(client), target, atol=1e-3)


def test_move_joints_beyond_a_limit_is_422_naming_the_joint(client):
    target = READY_POSE.copy()
    target[3] = 0.5  # joint 4 must stay below -0.0698
    before = joints(client)
    response = client.post("/api/robot/move/joints", json={"positions": target.tolist()})
    assert response.status_code == 422 and "joint 4" in response.json()["detail"]
    np.testing.assert_allclose(joints(client), before, atol=1e-4)


def test_move_joints_needs_seven_values(client):
    response = client.post("/api/robot/move/joints", json={"positions": [0.0] * 6})
    assert response.status_code == 422 and "positions" in response.json()["detail"]


def test_home_returns_to_the_ready_pose(client):
    client.post("/api/robot/jog", json={"dx": 0.08, "dz": -0.05}).raise_for_status()
    assert np.max(np.abs(joints(client) - READY_POSE)) > 0.05
    response = client.post("/api/robot/home")
    assert response.status_code == 200 and response.json()["kind"] == "home"
    np.testing.assert_allclose(joints(client), READY_POSE, atol=1e-3)


# -- gripper --------------------------------------------------------------------------------


def test_gripper_close_then_open_to_a_width(client):
    closed = client.post("/api/robot/gripper", json={"action": "close"})
    assert closed.status_code == 200, closed.text
    assert closed.json()["width"] < 0.005 and closed.json()["holding_object"] is None
    opened = client.post("/api/robot/gripper", json={"action": "open", "width": 0.05})
    assert opened.json()["width"] == pytest.approx(0.05, abs=0.002)
    assert state(client)["gripper_width"] == pytest.approx(0.05, abs=0.002)
    full = client.post("/api/robot/gripper", json={"action": "open"})
    assert full.json()["width"] == pytest.approx(0.08, abs=0.002)


@pytest.mark.parametrize("body", [{"action": "close", "width": 0.03}, {"action": "open", "width": 0.2},
                                  {"action": "squeeze"}, {}])
def test_bad_gripper_requests_are_422(client, body):
    assert client.post("/api/robot/gripper", json=body).status_code == 422


# -- non-blocking motion, busy and stop -----------------------------------------------------


def test_non_blocking_motion_answers_202_and_other_motions_get_409(client):
    accepted = start_slow_motion(client)
    assert accepted["status"] == "running" and accepted["state"]["moving"] is True
    for path, body in [("/api/robot/jog", {"dx": 0.01}),
                       ("/api/robot/move/joints", {**SLOW_MOVE, "wait": False}),
                       ("/api/robot/gripper", {"action": "close"})]:
        response = client.post(path, json=body)
        assert response.status_code == 409, (path, response.text)
        assert "busy" in response.json()["detail"]
    motion = client.get("/api/robot/motion").json()
    assert motion["motion_id"] == accepted["motion_id"] and motion["status"] == "running"


def test_wait_false_in_the_query_also_answers_while_the_motion_runs(client):
    response = client.post("/api/robot/move/joints?wait=false", json=SLOW_MOVE)
    assert response.status_code == 202
    assert response.json()["status"] == "running" and response.json()["state"]["moving"] is True


def test_non_blocking_refusal_is_still_422(client):
    response = client.post("/api/robot/move/pose", json={"position": [0.85, 0.6, 0.1], "wait": False})
    assert response.status_code == 422
    assert state(client)["moving"] is False


def wrist_rate(client, pause: float) -> tuple[float, np.ndarray]:
    """Speed of the wrist joint over ``pause`` wall seconds (rad per simulated second), and the
    joints at the end."""
    first = state(client)
    time.sleep(pause)
    second = state(client)
    travel = abs(second["joint_positions"][WRIST] - first["joint_positions"][WRIST])
    return travel / (second["time"] - first["time"]), np.array(second["joint_positions"])


def test_stop_halts_a_running_motion_and_frees_the_robot(client):
    accepted = start_slow_motion(client, STOPPABLE_MOVE)
    time.sleep(0.3)
    rate_before, _ = wrist_rate(client, 0.3)
    assert rate_before > 2e-5  # it is moving
    response = client.post("/api/robot/stop")
    assert response.status_code == 200
    assert response.json()["stopped_motion"] == accepted["motion_id"]
    assert response.json()["state"]["moving"] is False
    halted = np.array(response.json()["state"]["joint_positions"])
    assert halted[WRIST] > STOPPABLE_TARGET[WRIST] + 1.0  # well short of the goal
    rate_after, later = wrist_rate(client, 0.5)
    assert rate_after < rate_before / 20
    np.testing.assert_allclose(later, halted, atol=5e-4)
    assert client.get("/api/robot/motion").json()["status"] == "stopped"
    # The robot takes the next motion at once.
    assert client.post("/api/robot/jog", json={"dz": -0.02}).status_code == 200


def test_stop_when_idle_reports_no_motion(client):
    response = client.post("/api/robot/stop")
    assert response.status_code == 200 and response.json()["stopped_motion"] is None


def test_the_state_says_whether_the_estop_is_engaged(client):
    assert state(client)["estop_engaged"] is False
    client.post("/api/robot/estop")
    try:
        assert state(client)["estop_engaged"] is True
        assert client.post("/api/robot/stop").json()["state"]["estop_engaged"] is True
        assert client.post("/api/robot/jog", json={"dx": 0.01}).status_code == 409
    finally:
        cleared = client.post("/api/robot/estop/clear").json()
    assert cleared["state"]["estop_engaged"] is False and state(client)["estop_engaged"] is False


def test_estop_halts_a_motion_and_refuses_motion_until_cleared(client, ready_robot):
    moving = client.post("/api/robot/move/joints", json={
        "positions": [0.6, -0.4, 0.2, -2.0, 0.1, 1.7, 0.4], "speed": 0.1, "wait": False})
    assert moving.status_code == 202
    stopped = client.post("/api/robot/estop")
    assert stopped.status_code == 200 and stopped.json()["estop_engaged"] is True
    assert stopped.json()["stopped_motion"] == moving.json()["motion_id"]
    at = client.get("/api/robot/state").json()["joint_positions"]
    for request in (("/api/robot/jog", {"dx": 0.01}), ("/api/robot/home", {}),
                    ("/api/robot/gripper", {"action": "close"})):
        refused = client.post(request[0], json=request[1])
        assert refused.status_code == 409 and "emergency stop" in refused.json()["detail"]
    ready_robot.wait(0.2)
    assert client.get("/api/robot/state").json()["joint_positions"] == pytest.approx(at, abs=1e-3)
    assert client.post("/api/robot/estop/clear").json()["estop_engaged"] is False
    assert client.post("/api/robot/jog", json={"dx": 0.01}).status_code == 200
