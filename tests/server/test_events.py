"""The events WebSocket streams the robot's state at 10 Hz or more, and published events."""

import time

import pytest


def test_events_stream_robot_state_at_ten_hertz_or_more(client, ready_robot):
    with client.websocket_connect("/api/events") as ws:
        first = ws.receive_json()
        assert first["type"] == "robot_state"
        times, sim_times = [first["time"]], [first["data"]["time"]]
        while len(times) < 21:
            message = ws.receive_json()
            if message["type"] == "robot_state":
                times.append(message["time"])
                sim_times.append(message["data"]["time"])
                assert len(message["data"]["joint_positions"]) == 7
    rate = (len(times) - 1) / (times[-1] - times[0])
    assert rate >= 10
    assert sim_times == sorted(sim_times) and sim_times[-1] > sim_times[0]  # live, not a replay


def test_events_show_the_robot_moving(client, ready_robot):
    start_z = client.get("/api/robot/state").json()["ee_pose"]["position"][2]
    with client.websocket_connect("/api/events") as ws:
        client.post("/api/robot/jog", json={"dz": -0.08, "wait": False})
        deadline = time.monotonic() + 10
        zs = []
        while time.monotonic() < deadline and len(zs) < 40:
            message = ws.receive_json()
            if message["type"] == "robot_state":
                zs.append(message["data"]["ee_pose"]["position"][2])
        # the simulation runs faster than real time: the jog may be half done by the first state
        # the socket sends, so the start is read before it
        assert start_z - min(zs) > 0.05


def test_published_events_reach_every_subscriber(client, app):
    with client.websocket_connect("/api/events") as a, client.websocket_connect("/api/events") as b:
        app.state.events.publish("step_result", {"step": 3, "outcome": "succeeded"})
        for ws in (a, b):
            for _ in range(100):
                message = ws.receive_json()
                if message["type"] == "step_result":
                    assert message["data"] == {"step": 3, "outcome": "succeeded"}
                    break
            else:
                pytest.fail("the step_result event never arrived")
