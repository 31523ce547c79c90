"""Motion safety in one place (sim_backend/safety.py): every motion source — the jog and move API,
a replayed step, a controller's twists — is held to the same workspace box, joint limits and speed
limit; the e-stop latch holds for all of them and is never delayed by a lock; a client that goes
away in the middle of its jog stops the arm. All on a real simulated Panda."""

from __future__ import annotations

import socket
import threading
import time

import httpx
import numpy as np
import pytest

from server.core.config import Settings
from server.process import ServerProcess
from server.services.robot import RobotService
from sim_backend.kinematics import READY_POSE, Workspace
from sim_backend.robot import MotionRefused, Pose
from sim_backend.safety import EStopEngaged, SafeRobot, SafetyLimits

READY_XYZ = np.array([0.307, 0.0, 0.485])  # the end effector at READY_POSE
DOWN = (1.0, 0.0, 0.0, 0.0)


@pytest.fixture(scope="module")
def sim(lockstep_sim):
    return lockstep_sim


@pytest.fixture
def home(sim):
    sim.stop()
    sim.home()
    return sim


def ee(robot) -> np.ndarray:
    return np.array(robot.get_state().ee_pose.position)


# -- the workspace box ------------------------------------------------------------------------


def test_a_pose_outside_the_box_is_refused_and_nothing_moves(home):
    safe = SafeRobot(home, SafetyLimits(workspace=Workspace((0.2, -0.2, 0.1), (0.6, 0.2, 0.6))))
    before = ee(home)
    with pytest.raises(MotionRefused, match=r"y = 0\.300 m is outside \[-0\.200, 0\.200\]"):
        safe.move_to_pose(Pose((0.4, 0.3, 0.3), DOWN))
    home.wait(0.2)
    assert np.allclose(ee(home), before, atol=1e-4)
    safe.move_to_pose(Pose((0.4, 0.15, 0.3), DOWN))  # inside: goes
    assert np.allclose(ee(home), (0.4, 0.15, 0.3), atol=2e-3)


def test_a_joint_move_whose_path_leaves_the_box_is_refused_though_its_target_is_inside(home):
    # Turning the base from +1 to -1 rad swings the hand through x = 0.31 m: out of a box that
    # ends at x = 0.25 m, though both ends (x = 0.17 m) are in it.
    turned = lambda angle: np.concatenate([[angle], READY_POSE[1:]])  # noqa: E731
    home.move_to_joints(turned(1.0))
    safe = SafeRobot(home, SafetyLimits(workspace=Workspace((0.1, -0.3, 0.1), (0.25, 0.3, 0.6))))
    with pytest.raises(MotionRefused,
                       match=r"leaves the workspace at [1-4]\d% of the way: x = 0\.2[5-9]\d m is outside"):
        safe.move_to_joints(turned(-1.0))
    assert home.get_state().joint_positions[0] == pytest.approx(1.0, abs=1e-3)
    safe.move_to_joints(turned(0.75))  # stays in the box: goes
    assert home.get_state().joint_positions[0] == pytest.approx(0.75, abs=1e-3)


def test_joint_targets_beyond_the_limits_and_bad_values_are_refused(home):
    safe = SafeRobot(home)
    with pytest.raises(MotionRefused, match="joint 4 = 0.500 rad is outside"):
        safe.move_to_joints(np.concatenate([READY_POSE[:3], [0.5], READY_POSE[4:]]))
    with pytest.raises(MotionRefused, match="NaN"):
        safe.move_to_pose(Pose((0.4, float("nan"), 0.3), DOWN))
    with pytest.raises(MotionRefused, match="gripper width"):
        safe.open_gripper(0.2)
    with pytest.raises(MotionRefused, match="speed must be in"):
        safe.move_to_joints(READY_POSE, speed=0.0)


def test_a_twist_toward_the_boundary_stops_at_it(home):
    floor = READY_XYZ[2] - 0.05
    safe = SafeRobot(home, SafetyLimits(workspace=Workspace((0.1, -0.5, floor), (0.8, 0.5, 0.8))))
    for _ in range(15):  # a controller driving straight down for 1.5 s at 0.2 m/s
        safe.set_ee_velocity((0.0, 0.0, -0.2), duration=0.15)
        home.wait(0.1)
    home.wait_until_idle(5.0)
    assert ee(home)[2] >= floor - 0.003
    assert ee(home)[2] < floor + 0.01  # it did go down to the boundary


# -- speed ---------------------------------------------------------------------------------------


def test_the_speed_limit_caps_every_motion(home):
    target = Pose((0.45, 0.1, 0.35), DOWN)
    fast = home.move_to_pose(target).duration
    home.home()
    quarter = home.move_to_pose(target, speed=0.25).duration
    home.home()
    capped = SafeRobot(home, SafetyLimits(speed_limit=0.25)).move_to_pose(target, speed=1.0).duration
    assert quarter > 2.0 * fast
    assert capped == pytest.approx(quarter, rel=0.05)


def test_the_speed_limit_scales_twists_down(home):
    safe = SafeRobot(home, SafetyLimits(speed_limit=0.25))  # 0.3 m/s x 0.25
    safe.set_ee_velocity((0.3, 0.0, 0.0), duration=1.0)
    home.wait(0.3)  # past the acceleration ramp
    start = home.get_state()
    home.wait(0.5)
    end = home.get_state()
    home.stop()
    speed = (end.ee_pose.position[0] - start.ee_pose.position[0]) / (end.time - start.time)
    assert 0.05 < speed <= 0.075 + 0.005


def test_limits_come_from_the_settings_and_the_api_reports_them(app_factory, monkeypatch):
    monkeypatch.setenv("COBOT_WORKSPACE_LOWER", "[0.2, -0.4, 0.05]")
    monkeypatch.setenv("COBOT_SPEED_LIMIT", "0.5")
    settings = Settings()
    assert settings.safety_limits().workspace.lower == (0.2, -0.4, 0.05)
    _, client = app_factory(workspace_lower=(0.2, -0.4, 0.05), speed_limit=0.5)
    limits = client.get("/api/robot/limits").json()
    assert limits["workspace"]["lower"] == [0.2, -0.4, 0.05] and limits["speed_limit"] == 0.5
    refused = client.post("/api/robot/move/pose", json={"position": [0.15, 0.0, 0.3]})
    assert refused.status_code == 422 and "x = 0.150 m is outside [0.200" in refused.json()["detail"]
    monkeypatch.setenv("COBOT_WORKSPACE_UPPER", "[0.1, 0.4, 0.8]")
    with pytest.raises(ValueError, match="must be below COBOT_WORKSPACE_UPPER"):
        Settings()


def test_a_replayed_step_outside_the_box_is_refused(app_factory, robot, ready_robot, tmp_path):
    """A step recorded where a later, smaller box no longer reaches."""
    url = f"sqlite:///{tmp_path / 'shared.db'}"
    _, recorder = app_factory(database_url=url)
    demo = recorder.post("/api/demonstrations", json={"name": "out of the box"}).json()["id"]
    assert recorder.post("/api/robot/move/pose", json={"position": [0.45, 0.25, 0.3]}).status_code == 200
    step = recorder.post(f"/api/demonstrations/{demo}/steps", json={"action": "move"})
    assert step.status_code == 201
    recorder.post("/api/robot/home")

    _, client = app_factory(database_url=url, workspace_upper=(0.85, 0.2, 0.85))
    for controller in ("joint", "cartesian"):
        before = np.array(robot.get_state().joint_positions)
        run = client.post(f"/api/demonstrations/{demo}/replay",
                          json={"controllers": {str(step.json()["id"]): controller}}).json()
        while run["status"] in ("running", "paused"):
            time.sleep(0.05)
            run = client.get(f"/api/replays/{run['id']}").json()
        assert run["status"] == "failed", run
        assert "leaves the workspace" in run["results"][0]["error"], run
        assert "m is outside [-0.650, 0.200]" in run["results"][0]["error"], run
        assert np.allclose(robot.get_state().joint_positions, before, atol=1e-3)


# -- the e-stop ----------------------------------------------------------------------------------


@pytest.fixture
def safe_service(home):
    svc = RobotService(home, camera_fps=5)
    yield svc
    svc.clear_estop()
    svc.close()


def test_the_estop_refuses_a_controller_commanding_the_arm_directly(safe_service, home):
    safe_service.estop()
    with pytest.raises(EStopEngaged):
        safe_service.robot.set_ee_velocity((0.1, 0.0, 0.0), duration=0.5)
    with pytest.raises(EStopEngaged):
        safe_service.robot.move_to_pose(Pose((0.4, 0.0, 0.3), DOWN))
    before = ee(home)
    home.wait(0.3)
    assert np.allclose(ee(home), before, atol=1e-4)
    safe_service.clear_estop()
    safe_service.robot.set_ee_velocity((0.1, 0.0, 0.0), duration=0.3)
    home.wait(0.5)
    assert ee(home)[0] > before[0] + 0.005


def test_a_twist_racing_the_estop_never_moves_the_arm_after_it(safe_service, home):
    """A controller thread sends twists as fast as it can; the e-stop comes in between."""
    running = threading.Event()
    done = threading.Event()

    def controller() -> None:
        while not done.is_set():
            try:
                safe_service.robot.set_ee_velocity((0.05, 0.0, 0.0), duration=0.5)
                running.set()
            except EStopEngaged:
                pass

    thread = threading.Thread(target=controller, daemon=True)
    thread.start()
    assert running.wait(10)
    home.wait(0.2)
    safe_service.estop()
    home.wait(0.5)  # the deceleration after the stop
    after_stop = ee(home)
    home.wait(0.5)
    done.set()
    thread.join(5)
    assert np.allclose(ee(home), after_stop, atol=2e-4)
    assert not home.get_state().moving


def test_the_estop_is_not_delayed_by_a_request_holding_the_locks(safe_service, home):
    """A request stuck in the service (its motion lock) and in planning (the IK solver's lock)."""
    held = threading.Event()
    release = threading.Event()

    def stuck() -> None:
        with safe_service._lock, home._kin._lock:
            held.set()
            release.wait(10)

    thread = threading.Thread(target=stuck, daemon=True)
    thread.start()
    try:
        assert held.wait(5)
        started = time.monotonic()
        safe_service.estop()
        assert time.monotonic() - started < 0.5
        assert safe_service.estop_engaged
    finally:
        release.set()
        thread.join(5)
    with pytest.raises(EStopEngaged):
        safe_service.move_joints(READY_POSE, 1.0)


# -- a client that goes away ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def realtime_server(tmp_path_factory):
    """A real ``cobot serve`` on the wall clock: a slow jog takes seconds."""
    process = ServerProcess(tmp_path_factory.mktemp("safety-server"),
                            {"COBOT_AUTO_TRAIN": "false", "COBOT_REALTIME": "true",
                             "COBOT_EMBEDDED_WORKER": "false", "COBOT_SCENE_PRESET": "empty"})
    process.start()
    try:
        yield process
    finally:
        process.stop()


def send_jog(server: ServerProcess, body: str, query: str = "") -> socket.socket:
    """A jog request on a raw connection (so the test can drop it), answer not read."""
    connection = socket.create_connection(("127.0.0.1", server.port))
    connection.sendall((f"POST /api/robot/jog{query} HTTP/1.1\r\nHost: 127.0.0.1\r\n"
                        "Content-Type: application/json\r\n"
                        f"Content-Length: {len(body)}\r\n\r\n{body}").encode())
    return connection


def wait_for(predicate, timeout: float, what: str) -> float:
    start = time.monotonic()
    while not predicate():
        if time.monotonic() - start > timeout:
            raise AssertionError(f"{what} did not happen within {timeout} s")
        time.sleep(0.02)
    return time.monotonic() - start


def test_a_client_that_drops_mid_jog_stops_the_arm(realtime_server):
    api = httpx.Client(base_url=realtime_server.url, timeout=30)
    moving = lambda: api.get("/api/robot/state").json()["moving"]  # noqa: E731
    # 10 cm at 5 % speed: about 7 s of motion.
    connection = send_jog(realtime_server, '{"dz": -0.1, "speed": 0.05}')
    wait_for(moving, 10, "the jog starting")
    time.sleep(0.3)
    start_z = api.get("/api/robot/state").json()["ee_pose"]["position"][2]
    connection.close()
    stopped_after = wait_for(lambda: not moving(), 3, "the arm stopping")
    motion = api.get("/api/robot/motion").json()
    assert motion["kind"] == "jog" and motion["status"] == "stopped"
    end_z = api.get("/api/robot/state").json()["ee_pose"]["position"][2]
    assert start_z - end_z < 0.03  # far from the 10 cm asked for
    assert stopped_after < 1.0

    # Asked not to wait (wait=false), the client may leave: the motion goes on.
    connection = send_jog(realtime_server, '{"dz": 0.05, "speed": 0.05}', "?wait=false")
    wait_for(moving, 10, "the second jog starting")
    connection.close()
    time.sleep(1.0)
    assert moving()
    api.post("/api/robot/stop")
    api.close()


def test_a_step_whose_command_meets_the_estop_ends_cancelled_not_failed():
    """A controller's command may reach the latch a moment before its loop hears of the stop."""
    from types import SimpleNamespace

    from server.controllers.base import Outcome
    from server.controllers.motion import error_outcome
    from sim_backend.robot import RobotError

    running, stopping = SimpleNamespace(cancel=threading.Event()), SimpleNamespace(cancel=threading.Event())
    stopping.cancel.set()
    assert error_outcome(running, EStopEngaged()) is Outcome.CANCELLED
    assert error_outcome(stopping, RobotError("the camera renderer closed its pipe")) is Outcome.CANCELLED
    assert error_outcome(running, RobotError("the camera renderer closed its pipe")) is Outcome.FAILED
