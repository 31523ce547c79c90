"""The training API: start a run for a pick step (trained by ``cobot serve``'s embedded
consumer), follow it, list, cancel; refusals and conflicts."""

from __future__ import annotations

import time

import pytest


@pytest.fixture
def demo(app, client, pick_demonstration):
    return pick_demonstration(app.state.database)


def _wait_for(client, run_id, done, timeout=120.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        run = client.get(f"/api/training-runs/{run_id}").json()
        if done(run):
            return run
        time.sleep(0.2)
    raise AssertionError(f"run {run_id}: {run}")


def test_training_a_pick_step_runs_on_the_embedded_worker(client, demo, tiny_training):
    demo_id, _, pick = demo
    response = client.post(f"/api/demonstrations/{demo_id}/steps/{pick}/train",
                           json={"config": tiny_training})
    assert response.status_code == 202, response.text
    run = response.json()
    assert run["status"] == "queued" and run["total_iterations"] == 20 and run["step_id"] == pick

    done = _wait_for(client, run["id"], lambda r: r["status"] not in ("queued", "running"))
    assert done["status"] == "succeeded", done["error"]
    assert done["iteration"] == 20 and done["progress"] == 1.0 and len(done["loss_curve"]) == 20
    assert "q_accuracy" in done["metrics"]
    listed = client.get("/api/training-runs", params={"step_id": pick}).json()
    assert listed["total"] == 1 and listed["items"][0]["id"] == run["id"]


def test_a_second_run_while_one_is_active_is_a_conflict_and_cancel_stops_it(client, demo):
    demo_id, _, pick = demo
    url = f"/api/demonstrations/{demo_id}/steps/{pick}/train"
    run = client.post(url, json={"config": {"iterations": 100_000, "batch_size": 8}}).json()
    second = client.post(url)
    assert second.status_code == 409 and "already has an active" in second.json()["detail"]

    cancelled = client.post(f"/api/training-runs/{run['id']}/cancel")
    assert cancelled.status_code == 200 and cancelled.json()["status"] == "cancelled"
    again = client.post(f"/api/training-runs/{run['id']}/cancel")
    assert again.status_code == 409


def test_nonsense_config_is_422_naming_the_field(client, demo):
    demo_id, _, pick = demo
    response = client.post(f"/api/demonstrations/{demo_id}/steps/{pick}/train",
                           json={"config": {"iterations": 0, "lr": "fast"}})
    assert response.status_code == 422
    assert "config.iterations" in response.json()["detail"] and "config.lr" in response.json()["detail"]
    unknown = client.post(f"/api/demonstrations/{demo_id}/steps/{pick}/train", json={"config": {"epochs": 3}})
    assert unknown.status_code == 422 and "epochs" in unknown.json()["detail"]


def test_a_move_step_or_a_pick_without_hover_frame_is_refused(app, client, demo, pick_demonstration):
    demo_id, move, _ = demo
    response = client.post(f"/api/demonstrations/{demo_id}/steps/{move}/train")
    assert response.status_code == 422 and "only pick steps" in response.json()["detail"]
    blind_demo, _, blind_pick = pick_demonstration(app.state.database, hover_frame=False)
    response = client.post(f"/api/demonstrations/{blind_demo}/steps/{blind_pick}/train")
    assert response.status_code == 422 and "no hover frame" in response.json()["detail"]


def test_unknown_ids_are_404(client, demo):
    demo_id, _, pick = demo
    assert client.post(f"/api/demonstrations/{demo_id + 1000}/steps/{pick}/train").status_code == 404
    assert client.get("/api/training-runs/999999").status_code == 404
    assert client.post("/api/training-runs/999999/cancel").status_code == 404


def test_training_kinds_are_listed_and_an_unknown_kind_is_422_naming_the_known_ones(client, demo):
    kinds = client.get("/api/training-kinds").json()
    graspnet = next(k for k in kinds if k["name"] == "graspnet")
    assert graspnet["config_schema"]["properties"]["iterations"]["default"] == 1000
    demo_id, _, pick = demo
    response = client.post(f"/api/demonstrations/{demo_id}/steps/{pick}/train", json={"kind": "telepathy"})
    assert response.status_code == 422 and "unknown training kind 'telepathy'" in response.json()["detail"]
    assert "graspnet" in response.json()["detail"]
    assert client.get("/api/training-runs", params={"step_id": pick}).json()["total"] == 0
    assert client.get("/api/training-runs", params={"kind": "telepathy"}).status_code == 422
    listed = client.get("/api/training-runs", params={"kind": "graspnet"})  # every run so far is one
    every = client.get("/api/training-runs").json()["total"]
    assert listed.status_code == 200 and listed.json()["total"] == every
