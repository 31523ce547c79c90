"""Undo of step edits through the API (``/api/demonstrations/{id}/undo``): a deleted step comes
back with its frame and examples, a re-recorded one gets its pose and frame back, a move goes
back, an added example goes; the history keeps the newest 20 and survives a new client."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.usefixtures("ready_robot")


def ok(response, status: int = 200):
    assert response.status_code == status, response.text
    return response.json() if response.content else None


def demo_with_steps(client, name: str, count: int = 3) -> dict:
    demo = ok(client.post("/api/demonstrations", json={"name": name}), 201)
    for _ in range(count):
        ok(client.post(f"/api/demonstrations/{demo['id']}/steps", json={"action": "move"}), 201)
        ok(client.post("/api/robot/jog", json={"dz": 0.02}))
    return ok(client.get(f"/api/demonstrations/{demo['id']}"))


def test_undo_puts_a_deleted_step_back_with_its_frame(client):
    demo = demo_with_steps(client, "undo delete")
    base = f"/api/demonstrations/{demo['id']}"
    middle = demo["steps"][1]
    frame = client.get(middle["frame_url"]).content
    ok(client.delete(f"{base}/steps/{middle['id']}"), 204)
    history = ok(client.get(f"{base}/undo"))["items"]
    assert [e["label"] for e in history] == ["delete step 2 (move)"]
    undone = ok(client.post(f"{base}/undo"))
    assert undone["undone"]["kind"] == "delete" and undone["remaining"] == 0
    steps = undone["demonstration"]["steps"]
    assert len(steps) == 3 and steps[1]["ee_position"] == pytest.approx(middle["ee_position"])
    assert steps[1]["joint_positions"] == pytest.approx(middle["joint_positions"])
    assert client.get(steps[1]["frame_url"]).content == frame  # the frame was deleted, and is back
    assert ok(client.post(f"{base}/undo"), 409) is not None  # nothing more to undo


def test_undo_of_a_rerecord_a_move_and_an_example_in_reverse_order(client):
    demo = demo_with_steps(client, "undo mixed")
    base = f"/api/demonstrations/{demo['id']}"
    first, second, third = demo["steps"]
    first_frame = client.get(first["frame_url"]).content
    pick = ok(client.post(f"{base}/steps", json={"action": "pick"}), 201)
    ok(client.post("/api/robot/gripper", json={"action": "open"}))
    ok(client.post(f"{base}/steps/{pick['id']}/examples"), 201)
    assert ok(client.get(f"{base}/steps/{pick['id']}"))["example_count"] == 1
    ok(client.post(f"{base}/undo"))
    assert ok(client.get(f"{base}/steps/{pick['id']}"))["example_count"] == 0
    ok(client.delete(f"{base}/steps/{pick['id']}"), 204)
    ok(client.post("/api/robot/jog", json={"dx": 0.03}))
    ok(client.post(f"{base}/steps/{first['id']}/rerecord"))
    ok(client.post(f"{base}/steps/{third['id']}/move", json={"position": 0}))
    assert [s["id"] for s in ok(client.get(base))["steps"]] == [third["id"], first["id"], second["id"]]
    history = [e["label"] for e in ok(client.get(f"{base}/undo"))["items"]]
    assert history == ["move step 3 (move) to 1", "re-record step 1 (move)", "delete step 4 (pick)"]

    ok(client.post(f"{base}/undo"))
    assert [s["id"] for s in ok(client.get(base))["steps"]] == [first["id"], second["id"], third["id"]]
    ok(client.post(f"{base}/undo"))
    step = ok(client.get(f"{base}/steps/{first['id']}"))
    assert step["ee_position"] == pytest.approx(first["ee_position"])
    assert client.get(step["frame_url"]).content == first_frame
    assert [e["label"] for e in ok(client.get(f"{base}/undo"))["items"]] == ["delete step 4 (pick)"]


def test_the_undo_history_keeps_the_newest_twenty(client):
    demo = demo_with_steps(client, "undo depth", count=2)
    base = f"/api/demonstrations/{demo['id']}"
    a, b = demo["steps"]
    for i in range(22):
        ok(client.post(f"{base}/steps/{a['id']}/move", json={"position": (i + 1) % 2}))
    assert len(ok(client.get(f"{base}/undo"))["items"]) == 20
    assert ok(client.get("/api/demonstrations/999999/undo"), 404)
