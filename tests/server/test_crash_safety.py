"""Nothing an operator recorded is lost when the server dies: SIGKILL mid-way through a loop of
recordings, restart, and every acknowledged step is there, intact."""

from __future__ import annotations

import random
import threading
import time

import cv2
import httpx
import numpy as np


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
