"""The 3D view (viser): served on its own port by the app's lifespan, following the live robot,
showing the open demonstration's steps and the last replay's path, and moving the robot when a
client drags its gizmo (a real WebSocket client speaking viser's protocol)."""

from __future__ import annotations

import contextlib
import socket
import time

import httpx
import msgspec
import numpy as np
import pytest
import viser
from websockets.sync.client import connect

from server.process import free_port
from server.services.viewer import GIZMO
from sim_backend.robot import RobotBusy

MM = 1e-3


def wait_for(predicate, timeout: float = 20.0, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


@pytest.fixture(scope="module")
def viewer_app(app_factory):
    port = free_port()
    app, client = app_factory(viser_enabled=True, viser_port=port)
    return app, client, port


@contextlib.contextmanager
def viser_client(port: int, origin: str | None = None):
    """A WebSocket client of the viewer, as its web client connects: it counts as connected once
    it has sent where its camera looks from. ``origin``: as a browser on that page connects."""
    with connect(f"ws://127.0.0.1:{port}", subprotocols=[f"viser-v{viser.__version__}"],
                 max_size=None, open_timeout=10, origin=origin) as websocket:
        def send(message: dict) -> None:
            websocket.send(msgspec.msgpack.encode(message))

        send({"type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": [1.5, -1.0, 1.0],
              "fov": 1.0, "near": 0.01, "far": 100.0, "image_height": 600, "image_width": 800,
              "look_at": [0.4, 0.0, 0.2], "up_direction": [0.0, 0.0, 1.0]})
        yield send


@pytest.fixture
def viewer(viewer_app, robot):
    """The app's viewer, the robot idle at the ready pose with the gripper open."""
    app, client, port = viewer_app
    app.state.robot_service.stop()
    robot.open_gripper()
    robot.home()
    viewer = app.state.viewer
    if not viewer.snapshot()["meshes_loaded"]:
        with viser_client(port):  # the meshes are loaded when the first client comes
            wait_for(lambda: viewer.snapshot()["meshes_loaded"], 60, "the robot's meshes")
    return viewer


def ee(client) -> np.ndarray:
    return np.array(client.get("/api/robot/state").json()["ee_pose"]["position"])


def shown_ee(viewer) -> np.ndarray:
    return np.array(viewer.snapshot()["ee"]["position"])


def drag(send, position, wxyz) -> None:
    """What the web client sends while a user drags the gizmo to ``position``."""
    send({"type": "TransformControlsDragStartMessage", "name": GIZMO, "owner": ""})
    send({"type": "TransformControlsUpdateMessage", "name": GIZMO, "owner": "",
          "position": list(map(float, position)), "wxyz": list(map(float, wxyz))})
    send({"type": "TransformControlsDragEndMessage", "name": GIZMO, "owner": ""})


def test_the_view_serves_its_web_client_on_the_configured_port(viewer_app, viewer):
    _, client, port = viewer_app
    status = client.get("/api/viewer").json()
    assert status["enabled"] and status["port"] == port and status["reason"] is None
    assert status["hand_guiding"] is True
    page = httpx.get(f"http://127.0.0.1:{port}/", timeout=10)
    assert page.status_code == 200 and '<div id="root">' in page.text
    # every link of the URDF that has a visual is drawn with its mesh
    meshes = viewer.snapshot()["meshes"]
    assert len(meshes) == 11 and {m.split("/")[0] for m in meshes} == {
        *(f"panda_link{i}" for i in range(8)), "panda_hand", "panda_leftfinger", "panda_rightfinger"}


def test_the_robot_in_the_view_follows_a_jog(viewer_app, viewer):
    _, client, _ = viewer_app
    before = ee(client)
    hand_before = np.array(viewer.snapshot()["links"]["panda_hand"])
    np.testing.assert_allclose(shown_ee(viewer), before, atol=MM)
    response = client.post("/api/robot/jog", json={"dx": 0.05, "dy": -0.03, "dz": -0.04})
    assert response.status_code == 200, response.text
    after = ee(client)
    assert np.linalg.norm(after - before) > 0.06
    wait_for(lambda: np.linalg.norm(shown_ee(viewer) - after) < MM, 5, "the view's EE frame to follow")
    # the links are posed from the joints: the hand moved as the end effector did
    hand_after = np.array(viewer.snapshot()["links"]["panda_hand"])
    np.testing.assert_allclose(hand_after - hand_before, after - before, atol=2 * MM)


def test_each_step_of_the_open_demonstration_is_a_labelled_frame(viewer_app, viewer):
    app, client, _ = viewer_app
    demo = client.post("/api/demonstrations", json={"name": "viewer steps"}).json()
    other = client.post("/api/demonstrations", json={"name": "edited later"}).json()
    assert client.put("/api/viewer/demonstration", json={"demonstration_id": demo["id"]}).status_code == 200
    recorded = []
    for action, jog in (("move", {"dz": -0.05}), ("pick", {"dx": 0.04}), ("place", None)):
        if jog:
            assert client.post("/api/robot/jog", json=jog).status_code == 200
        response = client.post(f"/api/demonstrations/{demo['id']}/steps", json={"action": action})
        assert response.status_code == 201, response.text
        recorded.append(response.json())
    # a demonstration edited since must not take over the one the page has open
    assert client.post(f"/api/demonstrations/{other['id']}/steps", json={"action": "move"}).status_code == 201

    def shown():
        steps = viewer.snapshot()["steps"]
        return steps if viewer.snapshot()["demonstration_id"] == demo["id"] and len(steps) == 3 else None

    steps = wait_for(shown, 10, "three step frames")
    assert [s["label"] for s in steps] == ["1 move", "2 pick", "3 place"]
    for frame, step in zip(steps, recorded, strict=True):
        np.testing.assert_allclose(frame["position"], step["ee_position"], atol=1e-9)
        np.testing.assert_allclose(frame["wxyz"], [step["ee_orientation"][3], *step["ee_orientation"][:3]],
                                   atol=1e-9)
    assert client.get("/api/viewer").json()["shown_demonstration_id"] == demo["id"]

    # an edit shows: deleting the pick leaves two frames, renumbered
    pick = recorded[1]["id"]
    assert client.delete(f"/api/demonstrations/{demo['id']}/steps/{pick}").status_code == 204
    steps = wait_for(lambda: (s := viewer.snapshot()["steps"]) and len(s) == 2 and s, 10, "two frames")
    assert [s["label"] for s in steps] == ["1 move", "2 place"]
    np.testing.assert_allclose(steps[1]["position"], recorded[2]["ee_position"], atol=1e-9)

    # none chosen: the demonstration edited last
    assert client.post(f"/api/demonstrations/{other['id']}/steps", json={"action": "move"}).status_code == 201
    assert client.put("/api/viewer/demonstration", json={"demonstration_id": None}).status_code == 200
    wait_for(lambda: viewer.snapshot()["demonstration_id"] == other["id"], 10, "the last edited one")
    assert [s["label"] for s in viewer.snapshot()["steps"]] == ["1 move", "2 move"]
    assert client.put("/api/viewer/demonstration", json={"demonstration_id": 2**31 - 1}).status_code == 404


def test_the_path_of_the_last_replay_is_drawn(viewer_app, viewer):
    _, client, _ = viewer_app
    demo = client.post("/api/demonstrations", json={"name": "viewer replay"}).json()
    for position in ([0.45, 0.15, 0.35], [0.55, -0.12, 0.3]):
        assert client.post("/api/robot/move/pose", json={"position": position}).status_code == 200
        assert client.post(f"/api/demonstrations/{demo['id']}/steps",
                           json={"action": "move"}).status_code == 201
    steps = client.get(f"/api/demonstrations/{demo['id']}").json()["steps"]
    first, last = (np.array(steps[i]["ee_position"]) for i in (0, -1))
    assert client.post("/api/robot/home").status_code == 200
    start = ee(client)
    response = client.post(f"/api/demonstrations/{demo['id']}/replay", json={"speed": 1.0})
    assert response.status_code == 202, response.text
    run_id = response.json()["id"]
    wait_for(lambda: client.get(f"/api/replays/{run_id}").json()["status"] == "succeeded", 60, "the replay")
    # the view draws the path as it is traced: wait for it to reach the last step
    snapshot = wait_for(lambda: (s := viewer.snapshot())["replay_run_id"] == run_id
                        and len(s["replay_path"]) > 20
                        and np.linalg.norm(np.array(s["replay_path"][-1]) - last) < 0.01 and s,
                        10, "the replay's path to reach the last step")
    path = np.array(snapshot["replay_path"])
    # from home through the first step to the last one, every sample in the workspace
    assert np.linalg.norm(path[0] - start) < 0.03
    assert np.min(np.linalg.norm(path - first, axis=1)) < 0.01
    assert np.linalg.norm(path[-1] - last) < 0.01
    assert np.all(np.linalg.norm(np.diff(path, axis=0), axis=1) < 0.05)  # a path, not a scatter


def test_dragging_the_gizmo_moves_the_robot_there(viewer_app, viewer):
    _, client, port = viewer_app
    state = client.get("/api/robot/state").json()
    start = np.array(state["ee_pose"]["position"])
    x, y, z, w = state["ee_pose"]["orientation"]
    target = start + [0.06, 0.04, -0.05]
    with viser_client(port) as send:
        drag(send, target, (w, x, y, z))
        wait_for(lambda: np.linalg.norm(ee(client) - target) < 2 * MM
                 and not client.get("/api/robot/state").json()["moving"], 20, "the robot at the target")
        assert viewer.message.startswith("Moved to")
        # no longer dragged, the gizmo sits on the end effector
        wait_for(lambda: np.linalg.norm(np.array(viewer.snapshot()["gizmo"]["position"]) - ee(client)) < MM,
                 5, "the gizmo on the end effector")


def test_another_sites_page_cannot_drag_the_gizmo(viewer_app, viewer):
    """A page of evil.example opens a WebSocket to the view's port and drags the gizmo: the
    connection is closed with 4403 and the robot stays; the view's own page may."""
    from websockets.exceptions import ConnectionClosed

    _, client, port = viewer_app
    state = client.get("/api/robot/state").json()
    start = np.array(state["ee_pose"]["position"])
    x, y, z, w = state["ee_pose"]["orientation"]
    with pytest.raises(ConnectionClosed) as closed:
        with viser_client(port, origin="http://evil.example") as send:
            for _ in range(20):
                drag(send, start + [0.0, 0.0, -0.05], (w, x, y, z))
                time.sleep(0.05)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 4403
    time.sleep(0.5)
    assert np.linalg.norm(ee(client) - start) < MM
    with viser_client(port, origin=f"http://127.0.0.1:{port}") as send:  # the view's own page
        drag(send, start + [0.0, 0.0, -0.03], (w, x, y, z))
        wait_for(lambda: np.linalg.norm(ee(client) - start - [0.0, 0.0, -0.03]) < 2 * MM, 20,
                 "the robot at the target")


def test_a_long_drag_sends_only_the_newest_position_while_the_robot_moves(viewer_app, viewer):
    app, client, port = viewer_app
    state = client.get("/api/robot/state").json()
    start = np.array(state["ee_pose"]["position"])
    x, y, z, w = state["ee_pose"]["orientation"]
    before = getattr(app.state.robot_service.last_motion, "motion_id", 0)
    positions = [start + [0.0, 0.01 * i, -0.005 * i] for i in range(1, 21)]
    with viser_client(port) as send:
        send({"type": "TransformControlsDragStartMessage", "name": GIZMO, "owner": ""})
        for position in positions:  # as a client sends them, a few milliseconds apart
            send({"type": "TransformControlsUpdateMessage", "name": GIZMO, "owner": "",
                  "position": position.tolist(), "wxyz": [w, x, y, z]})
        send({"type": "TransformControlsDragEndMessage", "name": GIZMO, "owner": ""})
        wait_for(lambda: np.linalg.norm(ee(client) - positions[-1]) < 2 * MM
                 and not client.get("/api/robot/state").json()["moving"],
                 20, "the robot at the last position")
    motions = app.state.robot_service.last_motion.motion_id - before
    assert 1 <= motions < len(positions) / 2, motions


def test_a_drag_outside_the_workspace_is_refused_and_the_robot_stays(viewer_app, viewer):
    _, client, port = viewer_app
    state = client.get("/api/robot/state").json()
    start = np.array(state["ee_pose"]["position"])
    x, y, z, w = state["ee_pose"]["orientation"]
    below_the_table = [start[0], start[1], -0.2]
    with viser_client(port) as send:
        drag(send, below_the_table, (w, x, y, z))
        wait_for(lambda: viewer.message.startswith("Refused"), 10, "the refusal")
    assert "workspace" in viewer.message and "z = -0.200" in viewer.message, viewer.message
    time.sleep(0.3)
    np.testing.assert_allclose(ee(client), start, atol=MM)
    wait_for(lambda: np.linalg.norm(np.array(viewer.snapshot()["gizmo"]["position"]) - start) < MM,
             5, "the gizmo back on the end effector")


def test_a_drag_while_another_motion_runs_is_refused_as_busy(viewer_app, viewer, robot):
    app, client, port = viewer_app
    slow = client.post("/api/robot/move/joints", json={
        "positions": [0.8, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785], "speed": 0.001, "wait": False})
    assert slow.status_code == 202, slow.text
    try:
        position = ee(client)
        with viser_client(port) as send:
            drag(send, position + [0.0, 0.0, 0.05], (0.0, 1.0, 0.0, 0.0))
            wait_for(lambda: viewer.message.startswith("Refused"), 10, "the refusal")
        assert "busy" in viewer.message
        with pytest.raises(RobotBusy):  # the slow move still runs: the drag did not replace it
            app.state.robot_service.move_pose(position, None, 1.0, wait=False)
    finally:
        app.state.robot_service.stop()


def test_the_view_moves_nothing_when_it_places_its_gizmo(viewer_app, viewer):
    """The gizmo follows the robot (set by the server): that is no drag and moves nothing."""
    app, client, _ = viewer_app
    motions = app.state.robot_service.last_motion
    assert client.post("/api/robot/jog", json={"dz": 0.03}).status_code == 200
    jog = app.state.robot_service.last_motion
    assert jog is not motions and jog.kind == "jog"
    wait_for(lambda: np.linalg.norm(np.array(viewer.snapshot()["gizmo"]["position"]) - ee(client)) < MM,
             5, "the gizmo to follow")
    time.sleep(0.3)
    assert app.state.robot_service.last_motion is jog


def test_a_taken_port_leaves_the_app_up_without_the_view(app_factory):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        app, client = app_factory(viser_enabled=True, viser_port=port)
        status = client.get("/api/viewer").json()
        assert status["enabled"] is False and status["port"] is None
        assert f"port {port}" in status["reason"] and "COBOT_VISER_PORT" in status["reason"]
        assert client.get("/api/health").json()["robot_connected"] is True
        assert app.state.viewer.snapshot() == {}


def test_with_an_api_token_the_view_has_no_gizmo(app_factory):
    app, client = app_factory(viser_enabled=True, viser_port=0, api_token="s3cret")
    status = client.get("/api/viewer", headers={"Authorization": "Bearer s3cret"}).json()
    assert status["enabled"] is True and status["port"] > 0 and status["hand_guiding"] is False
    assert app.state.viewer.gizmo is None and app.state.viewer.snapshot()["gizmo"] is None
    # nor does it load the robot's meshes (a second or two of work) while nobody looks
    time.sleep(1.0)  # ticks of the viewer's thread
    assert app.state.viewer.snapshot()["meshes"] == []


def test_turned_off_the_view_says_so(app_factory):
    app, client = app_factory()  # the tests' environment: COBOT_VISER_ENABLED=false
    assert app.state.viewer is None
    status = client.get("/api/viewer").json()
    assert status == {"enabled": False, "port": None, "reason": "the 3D view is turned off "
                      "(COBOT_VISER_ENABLED=false)", "hand_guiding": False, "demonstration_id": None,
                      "shown_demonstration_id": None}
    demo = client.post("/api/demonstrations", json={"name": "no view"}).json()
    assert client.put("/api/viewer/demonstration", json={"demonstration_id": demo["id"]}).status_code == 200
