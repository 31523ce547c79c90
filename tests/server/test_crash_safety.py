"""Nothing an operator recorded is lost when the server dies: SIGKILL mid-way through a loop of
recordings, or right after edits of every kind, restart, and every acknowledged write is there,
intact, in a database that passes SQLite's integrity check."""

from __future__ import annotations

import random
import threading
import time

import cv2
import httpx
import numpy as np

from server.db.backup import sqlite_integrity_errors


def test_acknowledged_steps_survive_a_sigkill_of_the_server(live_server_factory):
    server = live_server_factory(COBOT_REALTIME="false", COBOT_SCENE_PRESET="default")
    with httpx.Client(base_url=server.url, timeout=30) as client:
        demo = client.post("/api/demonstrations", json={"name": "crash test"}).json()
        acknowledged: list[dict] = []
        stop = threading.Event()

        def record_until_killed() -> None:
            while not stop.is_set():
                try:
                    dx = random.uniform(-0.03, 0.03)
                    client.post("/api/robot/jog", json={"dx": dx, "dy": -dx / 2})
                    response = client.post(f"/api/demonstrations/{demo['id']}/steps",
                                           json={"action": "move"})
                except httpx.HTTPError:
                    return  # the server is gone
                if response.status_code == 201:
                    acknowledged.append(response.json())

        recorder = threading.Thread(target=record_until_killed)
        recorder.start()
        deadline = time.monotonic() + 60
        while len(acknowledged) < 6 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(random.uniform(0.0, 0.3))  # somewhere inside a recording, most likely
        server.kill()
        stop.set()
        recorder.join(30)
    assert len(acknowledged) >= 6

    restarted = live_server_factory(COBOT_REALTIME="false")
    with httpx.Client(base_url=restarted.url, timeout=30) as client:
        stored = client.get(f"/api/demonstrations/{demo['id']}").json()
        steps = {step["id"]: step for step in stored["steps"]}
        assert [s["position"] for s in stored["steps"]] == list(range(len(stored["steps"])))
        for ack in acknowledged:
            step = steps[ack["id"]]
            assert step["ee_position"] == ack["ee_position"]
            assert step["joint_positions"] == ack["joint_positions"]
            png = client.get(step["frame_url"])
            assert png.status_code == 200
            image = cv2.imdecode(np.frombuffer(png.content, np.uint8), cv2.IMREAD_COLOR)
            assert image.shape == (480, 640, 3)


def test_every_kind_of_acknowledged_write_survives_a_sigkill_and_the_database_stays_sound(
        live_server_factory, tmp_path):
    database_file = tmp_path / "data" / "cobot.db"  # live_server_factory's data dir
    server = live_server_factory(COBOT_REALTIME="false")
    with httpx.Client(base_url=server.url, timeout=30) as client:
        def ok(response: httpx.Response, status: int = 200) -> dict:
            assert response.status_code == status, response.text
            return response.json() if response.content else {}

        kept, edited, deleted = (ok(client.post("/api/demonstrations", json={"name": name}), 201)["id"]
                                 for name in ("kept", "edited", "deleted"))
        steps = {(demo, action): ok(client.post(f"/api/demonstrations/{demo}/steps",
                                                json={"action": action}), 201)["id"]
                 for demo, action in ((kept, "move"), (kept, "pick"), (kept, "place"),
                                      (edited, "move"), (edited, "place"), (deleted, "move"))}
        ok(client.patch(f"/api/demonstrations/{kept}", json={"name": "kept, renamed"}))
        ok(client.post(f"/api/demonstrations/{kept}/steps/{steps[kept, 'pick']}/examples"), 201)
        ok(client.patch(f"/api/demonstrations/{edited}/steps/{steps[edited, 'place']}",
                        json={"controller": "joint"}))
        ok(client.delete(f"/api/demonstrations/{edited}/steps/{steps[edited, 'move']}"), 204)
        ok(client.delete(f"/api/demonstrations/{deleted}"), 204)
        acknowledged = {demo: ok(client.get(f"/api/demonstrations/{demo}")) for demo in (kept, edited)}
        server.kill()  # at once: no shutdown handler, no checkpoint

    assert sqlite_integrity_errors(database_file) == []  # as the crash left it
    restarted = live_server_factory(COBOT_REALTIME="false")
    with httpx.Client(base_url=restarted.url, timeout=30) as client:
        for demo, before in acknowledged.items():
            assert client.get(f"/api/demonstrations/{demo}").json() == before
        assert acknowledged[kept]["name"] == "kept, renamed"
        assert [s["action"] for s in acknowledged[kept]["steps"]] == ["move", "pick", "place"]
        assert acknowledged[kept]["steps"][1]["example_count"] == 1
        assert [(s["action"], s["controller"]) for s in acknowledged[edited]["steps"]] == [("place", "joint")]
        assert client.get(f"/api/demonstrations/{deleted}").status_code == 404
        for before in acknowledged.values():
            for step in before["steps"]:
                assert client.get(step["frame_url"]).status_code == 200
    restarted.stop()
    assert sqlite_integrity_errors(database_file) == []


def _start_a_slow_replay(client: httpx.Client) -> dict:
    """A demonstration of three far-apart moves, replayed at 5 % speed in real time: it takes
    long enough to be killed in its second step."""
    demo = client.post("/api/demonstrations", json={"name": "slow replay"}).json()
    for jogs in ([], [{"dx": 0.1, "dz": -0.1}] * 2, [{"dx": -0.1, "dz": 0.1}] * 2):
        for jog in jogs:
            moved = client.post("/api/robot/jog", json=jog)
            assert moved.status_code == 200, moved.text
        recorded = client.post(f"/api/demonstrations/{demo['id']}/steps", json={"action": "move"})
        assert recorded.status_code == 201, recorded.text
    run = client.post(f"/api/demonstrations/{demo['id']}/replay",
                      json={"speed": 0.05, "controllers": {}})
    assert run.status_code == 202, run.text
    return run.json()


def _wait_for_step(client: httpx.Client, run_id: int, index: int, timeout: float = 60) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        run = client.get(f"/api/replays/{run_id}").json()
        assert run["status"] == "running", run
        if run["current_index"] == index:
            return run
        time.sleep(0.05)
    raise AssertionError(f"replay {run_id} did not reach step {index}")


def _assert_closed_as_interrupted(client: httpx.Client, run_id: int, reached: dict) -> None:
    run = client.get(f"/api/replays/{run_id}").json()
    assert run["status"] == "interrupted", run
    assert run["current_index"] == reached["current_index"] == 1  # the step it had reached
    assert run["results"] == reached["results"]  # the first step's outcome is kept
    assert run["finished_at"] is not None
    assert "during step 2" in run["error"] and "robot was left stopped" in run["error"]
    assert client.post(f"/api/replays/{run_id}/stop").status_code == 409  # finished, as it says
    assert client.get("/api/robot/state").json()["moving"] is False


def test_a_replay_running_when_the_server_is_killed_is_closed_as_interrupted_at_start_up(
        live_server_factory):
    server = live_server_factory()
    with httpx.Client(base_url=server.url, timeout=30) as client:
        run = _start_a_slow_replay(client)
        reached = _wait_for_step(client, run["id"], 1)
        server.kill()

    restarted = live_server_factory()
    with httpx.Client(base_url=restarted.url, timeout=30) as client:
        _assert_closed_as_interrupted(client, run["id"], reached)


def test_on_postgresql_too_and_a_live_servers_replay_is_left_alone(live_server_factory, postgres_url):
    """Servers sharing a PostgreSQL database: a restarted one's start-up closes the killed one's
    replay, not the (paused) replay of another live server."""
    env = {"COBOT_DATABASE_URL": postgres_url, "COBOT_EMBEDDED_WORKER": "false"}
    killed, alive = live_server_factory(**env), live_server_factory(**env)
    with httpx.Client(base_url=killed.url, timeout=30) as client, \
            httpx.Client(base_url=alive.url, timeout=30) as other:
        run = _start_a_slow_replay(client)
        reached = _wait_for_step(client, run["id"], 1)
        running = _start_a_slow_replay(other)
        assert other.post(f"/api/replays/{running['id']}/pause").status_code == 200
        killed.kill()

        restarted = live_server_factory(**env)
        with httpx.Client(base_url=restarted.url, timeout=30) as client:
            _assert_closed_as_interrupted(client, run["id"], reached)
            assert client.get(f"/api/replays/{running['id']}").json()["status"] == "paused"
        other.post(f"/api/replays/{running['id']}/stop")


def test_a_replay_of_a_server_on_another_host_is_closed_once_its_heartbeat_is_stale(sqlite_url):
    from datetime import UTC, datetime, timedelta
    from types import SimpleNamespace

    from server.db.database import Database
    from server.db.models import ReplayRun
    from server.services.replays import ReplayService

    database = Database.open(sqlite_url)
    try:
        now = datetime.now(UTC)
        with database.transaction() as session:
            for heartbeat in (now - timedelta(seconds=60), now):
                session.add(ReplayRun(status="running", speed=1.0, step_indices=[0, 1], current_index=0,
                                      results=[], server_id="another-host/4242/abcdef",
                                      heartbeat_at=heartbeat))
        service = ReplayService(database, SimpleNamespace(active=None), stale_after_s=10)
        assert service.close_interrupted() == [1]
        assert [service.get(i).status for i in (1, 2)] == ["interrupted", "running"]
    finally:
        database.dispose()


def test_a_server_whose_replay_was_closed_by_another_stops_it(sqlite_url):
    """Its heartbeat was lost (say the database was away for longer than the stale time) and
    another server closed the run: the robot must then be stopped, as the row says."""
    from types import SimpleNamespace

    from server.db.database import Database
    from server.db.models import ReplayRun
    from server.services.replays import ReplayService

    database = Database.open(sqlite_url)
    try:
        stopped = []
        engine = SimpleNamespace(active=None, stop=lambda: stopped.append(True))
        service = ReplayService(database, engine)
        with database.transaction() as session:
            session.add(ReplayRun(status="running", speed=1.0, step_indices=[0], results=[],
                                  server_id=service.server_id))
        engine.active = SimpleNamespace(run_id=1, status=SimpleNamespace(finished=False))
        service.heartbeat()
        assert stopped == []  # still ours
        with database.transaction() as session:
            session.get(ReplayRun, 1).status = "interrupted"
        service.heartbeat()
        assert stopped == [True]
    finally:
        database.dispose()
