"""Demonstration, step, example and frame endpoints on the simulated robot:
/api/demonstrations/... and /api/frames/...."""

from __future__ import annotations

import hashlib
import itertools
import math
import uuid
import warnings

import cv2
import numpy as np
import pytest
from sqlalchemy import create_engine, func, select, text
from sqlalchemy.engine import make_url

from server.db.models import Frame, Step
from server.main import create_app
from server.services import demonstrations as store
from sim_backend.kinematics import READY_POSE
from sim_backend.sim_panda import top_down_orientation

with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

pytestmark = pytest.mark.usefixtures("ready_robot")

JSON = {"content-type": "application/json"}
MM = 1e-3
FRAME_SHAPE = (480, 640, 3)
# A joint move that lasts hours of simulated time: surely still running during the test.
SLOW_MOVE = {"positions": [0.8, *READY_POSE[1:].tolist()], "speed": 0.001, "wait": False}  # the slowest
CACHE = "public, max-age=31536000, immutable"


def ok(response, status: int = 200) -> dict:
    assert response.status_code == status, response.text
    return response.json() if response.content else {}


def create(client, name: str = "pick the lego") -> dict:
    return ok(client.post("/api/demonstrations", json={"name": name}), 201)


def record(client, demo_id: int, action: str = "move", **body) -> dict:
    return ok(client.post(f"/api/demonstrations/{demo_id}/steps", json={"action": action, **body}), 201)


def move_to(client, position, orientation=None, speed: float = 1.0) -> dict:
    body = {"position": list(position), "speed": speed}
    if orientation is not None:
        body["orientation"] = list(orientation)
    return ok(client.post("/api/robot/move/pose", json=body))["state"]


def decode(data: bytes) -> np.ndarray:
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None, "not a decodable image"
    return image


_views = itertools.count(1)


def new_view(client) -> dict:
    """Jog to a pose no other test of this module records at, so that the frame is not one
    stored before (frames are deduplicated); the robot state there."""
    k = next(_views)
    return ok(client.post("/api/robot/jog", json={"dx": 0.002 * (k % 20), "dy": -0.002 * (k // 20)}))["state"]


def fold_gripper_yaw(yaw: float) -> float:
    return (yaw + math.pi / 2) % math.pi - math.pi / 2


def table_counts(app) -> tuple[int, int]:
    with app.state.database.transaction() as session:
        return (session.scalar(select(func.count()).select_from(Step)),
                session.scalar(select(func.count()).select_from(Frame)))


@pytest.fixture(scope="module")
def postgres_api(robot, test_settings, postgres_server_url):
    """A second app around the same robot, storing into a fresh PostgreSQL database."""
    name = f"cobot_test_{uuid.uuid4().hex[:12]}"
    admin = create_engine(postgres_server_url, isolation_level="AUTOCOMMIT")
    with admin.connect() as connection:
        connection.execute(text(f'CREATE DATABASE "{name}"'))
    url = make_url(postgres_server_url).set(database=name).render_as_string(hide_password=False)
    try:
        app = create_app(test_settings.model_copy(update={"database_url": url}), robot=robot)
        with TestClient(app) as client:
            yield app, client
    finally:
        with admin.connect() as connection:
            connection.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
        admin.dispose()


@pytest.fixture(params=["sqlite", "postgresql"])
def api(request, app, client):
    """``(app, client)`` storing into SQLite, then into PostgreSQL."""
    return (app, client) if request.param == "sqlite" else request.getfixturevalue("postgres_api")


@pytest.fixture
def demo(client) -> dict:
    """A demonstration with one move step recorded at the ready pose."""
    created = create(client)
    record(client, created["id"])
    return ok(client.get(f"/api/demonstrations/{created['id']}"))


@pytest.fixture
def slow_motion(client, service):
    ok(client.post("/api/robot/move/joints", json=SLOW_MOVE), 202)
    yield
    service.stop()


# -- the whole workflow -------------------------------------------------------------------------


def test_pick_and_place_recorded_through_the_api_reads_back_identically(api, robot):
    _, client = api
    demo = create(client)
    assert demo["steps"] == [] and demo["step_count"] == 0
    lego = next(o for o in ok(client.get("/api/scene/objects")) if o["name"] == "lego")
    (x, y, z), yaw = robot.get_object("lego").top_down_grasp()
    down = top_down_orientation(fold_gripper_yaw(yaw))
    recorded, states = [], []

    states.append(move_to(client, (x, y, z + 0.12), down))
    recorded.append(record(client, demo["id"], "move"))
    states.append(move_to(client, (x, y, z), down, speed=0.5))
    recorded.append(record(client, demo["id"], "pick", controller="smart_grasp"))
    move_to(client, (x, y, z + 0.15), speed=0.5)
    bx, by, _ = robot.bin_center
    states.append(move_to(client, (bx, by, 0.3)))
    recorded.append(record(client, demo["id"], "move"))
    states.append(ok(client.get("/api/robot/state")))
    recorded.append(record(client, demo["id"], "place"))

    # Each step is the robot as it stood when recorded; pick and place then moved the gripper.
    for step, state in zip(recorded, states, strict=True):
        np.testing.assert_allclose(step["ee_position"], state["ee_pose"]["position"], atol=MM)
        np.testing.assert_allclose(step["joint_positions"], state["joint_positions"], atol=1e-3)
        assert abs(np.dot(step["ee_orientation"], state["ee_pose"]["orientation"])) > 1 - 1e-6
    assert [r["gripper"]["action"] for r in recorded] == [None, "close", None, "open"]
    assert recorded[1]["gripper_width"] > 0.07  # the pick keeps its open, pre-grasp width
    assert recorded[1]["gripper"]["holding_object"] == "lego"
    assert recorded[2]["gripper"]["holding_object"] == "lego"
    assert recorded[2]["gripper_width"] == pytest.approx(lego["size"][1] if lego["size"][1] < lego["size"][0]
                                                         else lego["size"][0], abs=0.01)
    assert recorded[3]["gripper"]["holding_object"] is None and recorded[3]["gripper"]["width"] > 0.07
    robot.wait(1.0)
    dropped = robot.get_object("lego")
    assert np.hypot(dropped.center[0] - bx, dropped.center[1] - by) < 0.1  # it fell into the bin

    stored = ok(client.get(f"/api/demonstrations/{demo['id']}"))
    assert stored["step_count"] == 4
    assert [s["position"] for s in stored["steps"]] == [0, 1, 2, 3]
    assert [s["action"] for s in stored["steps"]] == ["move", "pick", "move", "place"]
    keys = ("id", "action", "controller", "ee_position", "ee_orientation", "joint_positions",
            "gripper_width", "frame_id", "frame_url", "thumbnail_url")
    for step, ack in zip(stored["steps"], recorded, strict=True):
        assert {k: step[k] for k in keys} == {k: ack[k] for k in keys}  # exactly, not approximately
        assert step["example_count"] == 0
    assert stored["steps"][1]["controller"] == "smart_grasp" and stored["steps"][0]["controller"] is None

    shas = []
    for step in stored["steps"]:
        png = client.get(step["frame_url"])
        assert png.status_code == 200 and png.headers["content-type"] == "image/png"
        assert decode(png.content).shape == FRAME_SHAPE
        assert png.headers["cache-control"] == CACHE
        assert png.headers["etag"] == f'"{hashlib.sha256(png.content).hexdigest()}"'
        shas.append(png.headers["etag"])
        thumbnail = client.get(step["thumbnail_url"])
        assert thumbnail.status_code == 200 and thumbnail.headers["content-type"] == "image/jpeg"
        assert decode(thumbnail.content).shape == (120, 160, 3)
        assert len(thumbnail.content) < 20_000
        assert thumbnail.headers["cache-control"] == CACHE
        assert thumbnail.headers["etag"] == png.headers["etag"]
    # three different views: the place is recorded where the last move left the arm, so with the
    # lego settled in the fingers its frame may be the same, pixel for pixel, as that move's
    assert len(set(shas[:3])) == 3

    listed = ok(client.get("/api/demonstrations"))
    assert listed["items"][0]["id"] == demo["id"] and listed["items"][0]["step_count"] == 4


def test_the_recorded_frame_is_what_the_wrist_camera_sees(client, demo):
    step = demo["steps"][0]
    live = decode(ok_bytes(client.get("/api/camera/frame", params={"format": "png"})))
    stored = decode(ok_bytes(client.get(step["frame_url"])))
    assert np.mean(np.abs(live.astype(int) - stored.astype(int))) < 1.0


def ok_bytes(response) -> bytes:
    assert response.status_code == 200, response.text
    return response.content


def test_frames_answer_304_to_their_etag_and_404_for_unknown_ids(client, demo):
    step = demo["steps"][0]
    for url in (step["frame_url"], step["thumbnail_url"]):
        etag = client.get(url).headers["etag"]
        again = client.get(url, headers={"If-None-Match": etag})
        assert again.status_code == 304 and again.content == b"" and again.headers["etag"] == etag
        assert client.get(url, headers={"If-None-Match": '"other"'}).status_code == 200
    for url in ("/api/frames/999999.png", "/api/frames/999999/thumbnail.jpg", "/api/frames/0.png",
                f"/api/frames/{2**40}.png"):
        response = client.get(url)
        assert response.status_code == 404 and "frame" in response.json()["detail"]


# -- recording ----------------------------------------------------------------------------------


def test_pick_without_a_step_before_it_is_422_and_the_gripper_stays_open(app, client):
    demo = create(client)
    new_view(client)
    before = table_counts(app)
    response = client.post(f"/api/demonstrations/{demo['id']}/steps", json={"action": "pick"})
    assert response.status_code == 422
    assert "hover 'move'" in response.json()["detail"]
    record(client, demo["id"])
    response = client.post(f"/api/demonstrations/{demo['id']}/steps", json={"action": "pick", "position": 0})
    assert response.status_code == 422 and "hover" in response.json()["detail"]
    assert ok(client.get("/api/robot/state"))["gripper_width"] > 0.07
    assert table_counts(app) == (before[0] + 1, before[1] + 1)


def test_recording_while_the_robot_moves_is_409_and_writes_nothing(app, client, demo, slow_motion):
    before = table_counts(app)
    step = demo["steps"][0]
    base = f"/api/demonstrations/{demo['id']}"
    for path in (f"{base}/steps", f"{base}/steps/{step['id']}/rerecord"):
        response = client.post(path, json={"action": "move"} if path.endswith("steps") else None)
        assert response.status_code == 409, response.text
        assert "busy" in response.json()["detail"]
    assert table_counts(app) == before
    assert ok(client.get(base))["steps"][0]["ee_position"] == step["ee_position"]


def test_pick_or_place_is_refused_409_while_the_emergency_stop_is_engaged(app, client, demo):
    ok(client.post("/api/robot/estop"))
    try:
        before = table_counts(app)
        for action in ("pick", "place"):
            response = client.post(f"/api/demonstrations/{demo['id']}/steps", json={"action": action})
            assert response.status_code == 409 and "emergency stop" in response.json()["detail"]
        assert table_counts(app) == before
        assert record(client, demo["id"], "move")["gripper"]["action"] is None  # moves need no gripper
    finally:
        ok(client.post("/api/robot/estop/clear"))


def test_recording_at_a_position_inserts_before_the_later_steps(client, demo):
    first = demo["steps"][0]["id"]
    client.post("/api/robot/jog", json={"dz": -0.05}).raise_for_status()
    second = record(client, demo["id"])["id"]
    client.post("/api/robot/jog", json={"dx": 0.05}).raise_for_status()
    inserted = record(client, demo["id"], position=1)
    assert inserted["position"] == 1
    steps = ok(client.get(f"/api/demonstrations/{demo['id']}"))["steps"]
    assert [s["id"] for s in steps] == [first, inserted["id"], second]
    response = client.post(f"/api/demonstrations/{demo['id']}/steps", json={"action": "move", "position": 4})
    assert response.status_code == 422 and "0 to 3" in response.json()["detail"]


@pytest.mark.parametrize("body, field", [
    ({"action": "grab"}, "action"), ({}, "action"), ({"action": "move", "speed": 1}, "speed"),
    ({"action": "move", "position": -1}, "position"),
    ({"action": "move", "controller": "teleport"}, "controller"),
    ({"action": "move", "controller": "smart_grasp"}, "pick steps"),
])
def test_bad_recording_requests_are_422_and_render_nothing(app, client, service, demo, body, field):
    before, rendered = table_counts(app), service.camera.frames_rendered
    response = client.post(f"/api/demonstrations/{demo['id']}/steps", json=body)
    assert response.status_code == 422 and field in response.json()["detail"]
    assert table_counts(app) == before and service.camera.frames_rendered == rendered


def test_recording_twice_without_moving_stores_one_frame(app, client, robot):
    robot.reset_scene("single")  # nothing on the table creeps, so the image is exactly the same
    robot.wait(0.5)
    demo = create(client)
    frames_before = table_counts(app)[1]
    first, second = record(client, demo["id"]), record(client, demo["id"])
    assert first["frame_id"] == second["frame_id"]
    assert table_counts(app)[1] == frames_before + 1


def test_a_failure_inside_the_recording_transaction_leaves_no_step_and_no_frame(api, monkeypatch):
    app, client = api
    demo = create(client)
    new_view(client)
    before = table_counts(app)
    reached = []

    def insert_after_the_frame_then_fail(session, step):
        reached.append(session.scalar(select(func.count()).select_from(Frame)))
        raise RuntimeError("database went away")

    monkeypatch.setattr(store, "_insert_step", insert_after_the_frame_then_fail)
    with pytest.raises(RuntimeError, match="database went away"):
        client.post(f"/api/demonstrations/{demo['id']}/steps", json={"action": "move"})
    assert reached == [before[1] + 1]  # the frame had been written in the transaction
    assert table_counts(app) == before
    assert ok(client.get(f"/api/demonstrations/{demo['id']}"))["steps"] == []


# -- demonstrations -----------------------------------------------------------------------------


@pytest.mark.parametrize("body, field", [
    ({}, "name"), ({"name": ""}, "name"), ({"name": "   "}, "name"), ({"name": "x" * 201}, "name"),
    ({"name": "a", "colour": "red"}, "colour"), ({"name": "a", "description": "d" * 10_001}, "description")])
def test_create_validates_the_body(client, body, field):
    response = client.post("/api/demonstrations", json=body)
    assert response.status_code == 422 and field in response.json()["detail"]


def test_create_answers_201_with_a_location(client):
    response = client.post("/api/demonstrations", json={"name": "  duck  ", "description": "yellow"})
    assert response.status_code == 201
    body = response.json()
    assert (body["name"], body["description"], body["steps"]) == ("duck", "yellow", [])
    assert response.headers["location"] == f"/api/demonstrations/{body['id']}"
    assert body["created_at"].endswith(("Z", "+00:00"))


def test_list_pages_newest_first_and_validates_limits(client):
    ids = [create(client, f"page {i}")["id"] for i in range(3)]
    page = ok(client.get("/api/demonstrations", params={"limit": 2}))
    assert [d["id"] for d in page["items"]] == ids[::-1][:2] and page["limit"] == 2
    assert page["total"] >= 3
    rest = ok(client.get("/api/demonstrations", params={"limit": 1, "offset": 2}))
    assert [d["id"] for d in rest["items"]] == [ids[0]]
    for params in ({"limit": 0}, {"limit": 201}, {"offset": -1}, {"limit": "many"}):
        response = client.get("/api/demonstrations", params=params)
        assert response.status_code == 422 and list(params)[0] in response.json()["detail"]


def test_patch_renames_and_describes_a_demonstration(client, demo):
    url = f"/api/demonstrations/{demo['id']}"
    renamed = ok(client.patch(url, json={"name": "lego to bin"}))
    assert (renamed["name"], renamed["description"], renamed["step_count"]) == ("lego to bin", "", 1)
    described = ok(client.patch(url, json={"description": "second try"}))
    assert (described["name"], described["description"]) == ("lego to bin", "second try")
    for body, field in (({"name": None}, "name"), ({"name": ""}, "name"), ({"id": 3}, "id")):
        response = client.patch(url, json=body)
        assert response.status_code == 422 and field in response.json()["detail"]
    assert ok(client.get(url))["name"] == "lego to bin"


def test_duplicate_copies_steps_sharing_frames_and_delete_removes_one_copy(client):
    new_view(client)
    demo = create(client)
    record(client, demo["id"])
    demo = ok(client.get(f"/api/demonstrations/{demo['id']}"))
    url = f"/api/demonstrations/{demo['id']}"
    response = client.post(f"{url}/duplicate")
    copy = ok(response, 201)
    assert response.headers["location"] == f"/api/demonstrations/{copy['id']}"
    assert copy["name"] == "pick the lego (copy)" and copy["id"] != demo["id"]
    [original], [copied] = demo["steps"], copy["steps"]
    assert copied["id"] != original["id"] and copied["frame_url"] == original["frame_url"]
    assert copied["ee_position"] == original["ee_position"]
    named = ok(client.post(f"{url}/duplicate", json={"name": "variant"}), 201)
    assert named["name"] == "variant"

    assert client.delete(url).status_code == 204
    assert client.get(url).status_code == 404
    assert client.get(original["frame_url"]).status_code == 200  # the copies still use it
    for other in (copy, named):
        assert client.delete(f"/api/demonstrations/{other['id']}").status_code == 204
    assert client.get(original["frame_url"]).status_code == 404  # nothing uses it any more


def test_unknown_ids_are_404_naming_the_id(client, demo):
    base = f"/api/demonstrations/{demo['id']}"
    step = demo["steps"][0]["id"]
    cases = [
        ("get", "/api/demonstrations/999999", None, "demonstration 999999"),
        ("patch", "/api/demonstrations/999999", {"name": "x"}, "demonstration 999999"),
        ("delete", "/api/demonstrations/999999", None, "demonstration 999999"),
        ("post", "/api/demonstrations/999999/duplicate", None, "demonstration 999999"),
        ("post", "/api/demonstrations/999999/steps", {"action": "move"}, "demonstration 999999"),
        ("post", f"/api/demonstrations/{2**63}/steps", {"action": "move"}, f"demonstration {2**63}"),
        ("get", f"{base}/steps/999999", None, "step 999999"),
        ("patch", f"{base}/steps/999999", {"action": "place"}, "step 999999"),
        ("post", f"{base}/steps/999999/move", {"position": 0}, "step 999999"),
        ("post", f"{base}/steps/999999/rerecord", None, "step 999999"),
        ("delete", f"{base}/steps/999999", None, "step 999999"),
        ("post", f"{base}/steps/999999/examples", None, "step 999999"),
        ("get", f"{base}/steps/999999/examples", None, "step 999999"),
        ("delete", f"{base}/steps/{step}/examples/999999", None, "example 999999"),
    ]
    for method, url, body, words in cases:
        response = client.request(method, url, json=body)
        assert response.status_code == 404, (method, url, response.text)
        assert words in response.json()["detail"], (url, response.json())


def test_a_step_of_another_demonstration_is_404(client, demo):
    other = create(client, "other")
    step = demo["steps"][0]["id"]
    base = f"/api/demonstrations/{other['id']}/steps/{step}"
    for method, url, body in [("get", base, None), ("patch", base, {"controller": "joint"}),
                              ("post", f"{base}/move", {"position": 0}), ("delete", base, None),
                              ("post", f"{base}/rerecord", None)]:
        response = client.request(method, url, json=body)
        assert response.status_code == 404 and f"step {step}" in response.json()["detail"]
    assert len(ok(client.get(f"/api/demonstrations/{demo['id']}"))["steps"]) == 1


# -- editing steps ------------------------------------------------------------------------------


def test_patch_with_only_a_pose_recomputes_the_joints_by_ik(client, robot, demo):
    step = demo["steps"][0]
    url = f"/api/demonstrations/{demo['id']}/steps/{step['id']}"
    target = [0.45, 0.1, 0.25]
    orientation = list(top_down_orientation(0.4))
    updated = ok(client.patch(url, json={"ee_position": target, "ee_orientation": orientation}))
    assert updated["ee_position"] == target
    assert updated["joint_positions"] != step["joint_positions"]
    reached = robot.forward_kinematics(updated["joint_positions"])
    np.testing.assert_allclose(reached.position, target, atol=MM)
    assert abs(np.dot(reached.orientation, orientation)) > 1 - 1e-5
    assert ok(client.get(url))["joint_positions"] == updated["joint_positions"]


def test_patch_with_only_joints_recomputes_the_pose_and_normalizes_quaternions(client, robot, demo):
    step = demo["steps"][0]
    url = f"/api/demonstrations/{demo['id']}/steps/{step['id']}"
    joints = [0.3, -0.5, 0.1, -2.2, 0.0, 1.7, 0.9]
    updated = ok(client.patch(url, json={"joint_positions": joints}))
    expected = robot.forward_kinematics(joints)
    assert updated["joint_positions"] == joints
    np.testing.assert_allclose(updated["ee_position"], expected.position, atol=1e-9)
    both = ok(client.patch(url, json={"ee_position": [0.5, 0.0, 0.3], "ee_orientation": [1.0005, 0, 0, 0],
                                      "joint_positions": joints}))
    assert both["ee_orientation"] == [1.0, 0.0, 0.0, 0.0] and both["joint_positions"] == joints


def test_patch_changes_action_and_controller_override(client, demo):
    step = demo["steps"][0]
    url = f"/api/demonstrations/{demo['id']}/steps/{step['id']}"
    assert ok(client.patch(url, json={"controller": "cartesian"}))["controller"] == "cartesian"
    assert ok(client.patch(url, json={"controller": None}))["controller"] is None
    assert ok(client.patch(url, json={"action": "place"}))["action"] == "place"
    refused = client.patch(url, json={"action": "pick"})
    assert refused.status_code == 422 and "hover" in refused.json()["detail"]


@pytest.mark.parametrize("raw, words", [
    ('{"ee_position": [0.4, NaN, 0.3]}', "ee_position.1"),
    ('{"joint_positions": [0, -0.785, 0, -2.356, 0, Infinity, 0.785]}', "joint_positions.5"),
    ('{"ee_orientation": [0, 0, 0, 0.9]}', "unit quaternion"),
    ('{"ee_orientation": [0, 0, 0, 0]}', "unit quaternion"),
    ('{"ee_orientation": [1, 0, 0]}', "ee_orientation"),
    ('{"ee_position": [0.5, 0.0, -0.1]}', "outside the robot's workspace"),
    ('{"ee_position": [1.2, 0.0, 0.3]}', "x = 1.200 m is outside"),
    ('{"ee_position": [0.84, 0.64, 0.05]}', "unreachable"),
    ('{"joint_positions": [0, -0.785, 0, 0.5, 0, 1.571, 0.785]}', "joint 4"),
    ('{"joint_positions": [0, 1.7, 0, -0.5, 0, 1.5, 0]}', "z = -0.168 m is outside"),
    ('{"action": "grab"}', "action"),
    ('{"action": null}', "action cannot be null"),
    ('{"controller": "teleport"}', "unknown controller"),
    ('{"controller": "smart_grasp"}', "pick steps"),
    ('{"gripper_width": 0.02}', "gripper_width"),
])
def test_invalid_step_edits_are_422_and_change_nothing(client, demo, raw, words):
    step = demo["steps"][0]
    url = f"/api/demonstrations/{demo['id']}/steps/{step['id']}"
    response = client.patch(url, content=raw, headers=JSON)
    assert response.status_code == 422, response.text
    assert words in response.json()["detail"]
    after = ok(client.get(url))
    assert {k: after[k] for k in step if k != "example_count"} == \
        {k: step[k] for k in step if k != "example_count"}


def test_move_reorders_and_delete_closes_the_gap(client, demo):
    base = f"/api/demonstrations/{demo['id']}"
    first = demo["steps"][0]["id"]
    for dz in (-0.04, -0.04):
        client.post("/api/robot/jog", json={"dz": dz}).raise_for_status()
        record(client, demo["id"])
    _, second, third = [s["id"] for s in ok(client.get(base))["steps"]]
    moved = ok(client.post(f"{base}/steps/{first}/move", json={"position": 2}))
    assert [s["id"] for s in moved["steps"]] == [second, third, first]
    assert [s["position"] for s in moved["steps"]] == [0, 1, 2]
    for body in ({"position": 3}, {"position": -1}, {}):
        assert client.post(f"{base}/steps/{first}/move", json=body).status_code == 422
    assert client.delete(f"{base}/steps/{third}").status_code == 204
    steps = ok(client.get(base))["steps"]
    assert [(s["id"], s["position"]) for s in steps] == [(second, 0), (first, 1)]
    assert client.delete(f"{base}/steps/{third}").status_code == 404


def test_rerecord_takes_the_live_pose_and_frame(client):
    new_view(client)
    demo = create(client)
    step = record(client, demo["id"])
    url = f"/api/demonstrations/{demo['id']}/steps/{step['id']}"
    now = ok(client.post("/api/robot/jog", json={"dx": 0.05, "dz": -0.05}))["state"]
    updated = ok(client.post(f"{url}/rerecord"))
    np.testing.assert_allclose(updated["ee_position"], now["ee_pose"]["position"], atol=MM)
    assert updated["frame_id"] != step["frame_id"] and updated["id"] == step["id"]
    assert client.get(step["frame_url"]).status_code == 404  # the old frame went with it
    assert ok(client.get(url))["ee_position"] == updated["ee_position"]


# -- examples -----------------------------------------------------------------------------------


def test_examples_of_a_pick_step_are_added_listed_and_deleted(client, demo):
    base = f"/api/demonstrations/{demo['id']}"
    hover = demo["steps"][0]
    client.post("/api/robot/jog", json={"dz": -0.1}).raise_for_status()
    pick = record(client, demo["id"], "pick")
    client.post("/api/robot/gripper", json={"action": "open"}).raise_for_status()

    refused = client.post(f"{base}/steps/{hover['id']}/examples")
    assert refused.status_code == 422 and "pick steps only" in refused.json()["detail"]
    at = ok(client.post("/api/robot/jog", json={"dx": 0.03, "dz": 0.1}))["state"]
    example = ok(client.post(f"{base}/steps/{pick['id']}/examples"), 201)
    assert example["step_id"] == pick["id"]
    np.testing.assert_allclose(example["ee_position"], at["ee_pose"]["position"], atol=MM)
    assert decode(ok_bytes(client.get(example["frame_url"]))).shape == FRAME_SHAPE
    assert example["frame_id"] not in (hover["frame_id"], pick["frame_id"])
    client.post("/api/robot/jog", json={"dx": -0.03}).raise_for_status()
    second = ok(client.post(f"{base}/steps/{pick['id']}/examples"), 201)

    listed = ok(client.get(f"{base}/steps/{pick['id']}/examples"))
    assert [e["id"] for e in listed] == [example["id"], second["id"]]
    assert ok(client.get(f"{base}/steps/{pick['id']}"))["example_count"] == 2
    assert client.delete(f"{base}/steps/{pick['id']}/examples/{example['id']}").status_code == 204
    assert [e["id"] for e in ok(client.get(f"{base}/steps/{pick['id']}/examples"))] == [second["id"]]
    assert client.get(example["frame_url"]).status_code == 404
    assert client.delete(f"{base}/steps/{hover['id']}/examples/{second['id']}").status_code == 404
