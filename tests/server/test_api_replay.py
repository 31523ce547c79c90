"""The replay API: replay a stored demonstration (all, a range, one step) with chosen controllers,
follow the run, pause/resume/stop it, and read per-step results back."""

from __future__ import annotations

import math
import time

import pytest

from server.db.models import Demonstration
from sim_backend.sim_panda import top_down_orientation


def move_to(client, position, orientation) -> None:
    response = client.post("/api/robot/move/pose", json={"position": list(position),
                                                         "orientation": list(orientation)})
    assert response.status_code == 200, response.text


@pytest.fixture
def demonstration_id(client, ready_robot):
    """A pick-and-place of the lego brick, recorded through the API as an operator would."""
    robot = ready_robot
    info = robot.get_object("lego")
    (x, y, z), yaw = info.top_down_grasp()
    down = top_down_orientation((yaw + math.pi / 2) % math.pi - math.pi / 2)
    bx, by, _ = robot.bin_center
    demo_id = client.post("/api/demonstrations", json={"name": "lego to bin"}).json()["id"]
    for position, orientation, action in (((x, y, z + 0.25), down, "move"), ((x, y, z), down, "pick"),
                                          ((bx, by, 0.25), top_down_orientation(0.0), "move"),
                                          ((bx, by, 0.15), top_down_orientation(0.0), "place")):
        move_to(client, position, orientation)
        recorded = client.post(f"/api/demonstrations/{demo_id}/steps", json={"action": action})
        assert recorded.status_code == 201, recorded.text
    assert recorded.json()["gripper"]["holding_object"] is None  # placed: the lego is in the bin
    client.post("/api/robot/home")
    robot.reset_scene("default")
    robot.wait(0.3)
    return demo_id


def wait_finished(client, run_id: int, timeout: float = 60) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        run = client.get(f"/api/replays/{run_id}").json()
        if run["status"] not in ("running", "paused"):
            return run
        time.sleep(0.05)
    raise AssertionError("the replay did not finish")


def lego_in_bin(robot) -> bool:
    c = robot.get_object("lego").center
    bx, by, _ = robot.bin_center
    return abs(c[0] - bx) < 0.13 and abs(c[1] - by) < 0.13 and c[2] < 0.08


@pytest.mark.parametrize("controller", ["joint", "cartesian"])
def test_replay_with_each_controller_puts_the_object_in_the_bin(client, ready_robot, demonstration_id,
                                                                 controller, app):
    with app.state.database.session() as session:
        step_ids = [s.id for s in session.get(Demonstration, demonstration_id).steps]
    started = client.post(f"/api/demonstrations/{demonstration_id}/replay",
                          json={"controllers": {str(i): controller for i in step_ids}})
    assert started.status_code == 202 and started.json()["status"] == "running"
    run = wait_finished(client, started.json()["id"])
    assert run["status"] == "succeeded", run
    assert [r["controller"] for r in run["results"]] == [controller] * 4
    assert [r["outcome"] for r in run["results"]] == ["succeeded"] * 4
    assert run["results"][1]["holding_object"] == "lego"
    ready_robot.wait(1.0)
    assert lego_in_bin(ready_robot)
    listed = client.get("/api/replays", params={"demonstration_id": demonstration_id}).json()
    assert listed["items"][0]["id"] == run["id"]


def test_replaying_one_step_runs_only_that_step(client, demonstration_id, app):
    with app.state.database.session() as session:
        steps = session.get(Demonstration, demonstration_id).steps
        target_id, target = steps[2].id, list(steps[2].ee_position)
    started = client.post(f"/api/demonstrations/{demonstration_id}/steps/{target_id}/replay",
                          json={"controller": "cartesian"})
    run = wait_finished(client, started.json()["id"])
    assert [r["step_id"] for r in run["results"]] == [target_id]
    assert client.get("/api/robot/state").json()["ee_pose"]["position"] == pytest.approx(target, abs=0.002)


def test_stop_ends_the_run_and_jogging_meanwhile_is_refused(client, demonstration_id):
    run_id = client.post(f"/api/demonstrations/{demonstration_id}/replay", json={"speed": 0.2}).json()["id"]
    assert client.post("/api/robot/jog", json={"dx": 0.01}).status_code == 409
    paused = client.post(f"/api/replays/{run_id}/pause")
    assert paused.status_code == 200
    resumed = client.post(f"/api/replays/{run_id}/resume")
    assert resumed.status_code == 200
    stopped = client.post(f"/api/replays/{run_id}/stop")
    assert stopped.status_code == 200
    assert wait_finished(client, run_id)["status"] == "stopped"
    assert client.post(f"/api/replays/{run_id}/resume").status_code == 409


def test_replay_while_e_stopped_is_refused(client, demonstration_id):
    client.post("/api/robot/estop")
    try:
        refused = client.post(f"/api/demonstrations/{demonstration_id}/replay", json={})
        assert refused.status_code == 409 and "emergency stop" in refused.json()["detail"]
    finally:
        client.post("/api/robot/estop/clear")


@pytest.mark.parametrize("body, status, message", [
    ({"controllers": {"999999": "joint"}}, 422, "not part of"),
    ({"first": 2, "last": 9}, 422, "outside"),
    ({"speed": 0}, 422, "speed"),
])
def test_bad_replay_requests(client, demonstration_id, app, body, status, message):
    response = client.post(f"/api/demonstrations/{demonstration_id}/replay", json=body)
    assert response.status_code == status and message in response.json()["detail"]


def test_unknown_controller_empty_and_unknown_demonstrations(client, demonstration_id, app):
    with app.state.database.session() as session:
        step_id = session.get(Demonstration, demonstration_id).steps[0].id
    unknown = client.post(f"/api/demonstrations/{demonstration_id}/replay",
                          json={"controllers": {str(step_id): "telepathy"}})
    assert unknown.status_code == 422 and "unknown controller" in unknown.json()["detail"]
    with app.state.database.transaction() as session:
        empty = Demonstration(name="empty")
        session.add(empty)
        session.flush()
        empty_id = empty.id
    assert client.post(f"/api/demonstrations/{empty_id}/replay", json={}).status_code == 422
    assert client.post("/api/demonstrations/987654/replay", json={}).status_code == 404
    assert client.get("/api/replays/987654").status_code == 404
    names = {c["name"] for c in client.get("/api/controllers").json()}
    assert {"joint", "cartesian"} <= names


def test_changing_a_steps_controller_during_a_run_applies_when_that_step_starts(client, demonstration_id):
    steps = client.get(f"/api/demonstrations/{demonstration_id}").json()["steps"]
    run_id = client.post(f"/api/demonstrations/{demonstration_id}/replay", json={"speed": 0.5}).json()["id"]
    patched = client.patch(f"/api/demonstrations/{demonstration_id}/steps/{steps[2]['id']}",
                           json={"controller": "cartesian"})  # while step 0 or 1 runs
    assert patched.status_code == 200, patched.text
    run = wait_finished(client, run_id)
    assert run["status"] == "succeeded"
    assert [r["controller"] for r in run["results"]] == ["joint", "cartesian", "cartesian", "cartesian"]


def test_a_pick_that_misses_asks_for_another_example_until_one_is_recorded(client, ready_robot,
                                                                           demonstration_id, app):
    # the lego taken away: the pick step (smart grasp by default; without a model it falls back
    # to Cartesian, as the result says) closes on nothing
    ready_robot.remove_object("lego")
    with app.state.database.session() as session:
        steps = session.get(Demonstration, demonstration_id).steps
        hover_id, pick_id = steps[0].id, steps[1].id
    run = wait_finished(client,
                        client.post(f"/api/demonstrations/{demonstration_id}/replay", json={}).json()["id"])
    pick = run["results"][1]
    assert run["status"] == "failed" and pick["outcome"] == "missed" and pick["wants_example"] is True
    assert pick["controller"] == "cartesian" and pick["details"]["fallback_from"] == "smart_grasp"
    step_url = f"/api/demonstrations/{demonstration_id}/steps/{pick_id}"
    assert client.get(step_url).json()["wants_example"] is True
    assert client.get(
        f"/api/demonstrations/{demonstration_id}/steps/{hover_id}").json()["wants_example"] is False

    recorded = client.post(f"{step_url}/examples", json={})
    assert recorded.status_code == 201, recorded.text
    assert client.get(step_url).json()["wants_example"] is False


def test_an_object_dropped_after_the_pick_fails_the_next_step_and_stops_the_run(client, ready_robot,
                                                                                demonstration_id):
    """The lego slips out of the gripper (taken out of it here) while the arm carries it to the
    bin: the replay must not report success, nor open the gripper over the bin as if it held it."""
    robot = ready_robot
    run = client.post(f"/api/demonstrations/{demonstration_id}/replay",
                      json={"speed": 0.3, "controllers": {}}).json()
    deadline = time.monotonic() + 60
    while client.get(f"/api/replays/{run['id']}").json()["current_index"] != 2:  # carrying it to the bin
        assert time.monotonic() < deadline, client.get(f"/api/replays/{run['id']}").json()
        time.sleep(0.002)
    robot.set_object_pose("lego", (0.55, 0.25, 0.05))
    done = wait_finished(client, run["id"])
    assert done["status"] == "failed"
    pick, carry = done["results"][1], done["results"][-1]
    assert pick["outcome"] == "succeeded" and pick["holding_object"] == "lego"
    assert carry["outcome"] == "dropped" and "lego was dropped" in carry["error"]
    assert len(done["results"]) in (3, 4) and "dropped" in done["error"]
    assert not lego_in_bin(robot)


def test_controller_overrides_by_step_position(client, ready_robot, demonstration_id):
    steps = client.get(f"/api/demonstrations/{demonstration_id}").json()["steps"]
    url = f"/api/demonstrations/{demonstration_id}/replay"
    clash = client.post(url, json={"controllers": {str(steps[1]["id"]): "cartesian"},
                                   "controllers_by_position": {"1": "joint"}})
    assert clash.status_code == 422 and "two controllers" in clash.json()["detail"]
    beyond = client.post(url, json={"controllers_by_position": {"9": "joint"}})
    assert beyond.status_code == 422 and "positions 0..3" in beyond.json()["detail"]
    run = client.post(url,
                      json={"controllers_by_position": {"1": "cartesian", "3": "joint"}, "first": 0,
                            "last": 3})
    assert run.status_code == 202, run.text
    done = wait_finished(client, run.json()["id"])
    assert [r["controller"] for r in done["results"]] == ["joint", "cartesian", "joint", "joint"]
