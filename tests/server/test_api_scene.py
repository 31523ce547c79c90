"""Scene endpoints: /api/scene/*."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sim_backend.scene import OBJECT_LIBRARY, PLACEMENT_REGION, PRESETS, TABLE_TOP

pytestmark = pytest.mark.usefixtures("ready_robot")

DEFAULT_NAMES = [entry[0] for entry in PRESETS["default"]]
SOME_KIND = next(iter(OBJECT_LIBRARY))
URDF_KIND = "cube_small.urdf"  # a path relative to pybullet_data


def raw_json(body) -> dict:
    """Request arguments for a JSON body that may hold NaN or infinity (httpx refuses those)."""
    return {"content": json.dumps(body), "headers": {"content-type": "application/json"}}


def names(client) -> list[str]:
    response = client.get("/api/scene/objects")
    assert response.status_code == 200
    return [o["name"] for o in response.json()]


def add(client, **body) -> dict:
    response = client.post("/api/scene/objects", json={"kind": SOME_KIND, **body})
    assert response.status_code == 201, response.text
    return response.json()


def test_list_objects_shows_the_default_preset_with_geometry(client):
    objects = client.get("/api/scene/objects").json()
    assert [o["name"] for o in objects] == DEFAULT_NAMES
    for o in objects:
        assert len(o["position"]) == 3 and len(o["orientation"]) == 4
        assert all(s > 0 for s in o["size"])
        assert o["aabb_min"][2] < o["center"][2] < o["aabb_max"][2]


def test_library_lists_every_object_with_a_description_and_the_presets(client):
    body = client.get("/api/scene/library").json()
    assert [o["name"] for o in body["objects"]] == list(OBJECT_LIBRARY)
    assert all(o["description"] for o in body["objects"])
    assert set(body["presets"]) == set(PRESETS)


def test_add_object_at_a_position_rests_it_on_the_table(client):
    created = add(client, name="probe", position=[0.4, 0.1], yaw=0.3)
    assert created["name"] == "probe" and created["kind"] == SOME_KIND
    np.testing.assert_allclose(created["position"][:2], [0.4, 0.1], atol=1e-6)
    assert created["yaw"] == pytest.approx(0.3, abs=1e-6)
    assert created["aabb_min"][2] == pytest.approx(TABLE_TOP, abs=0.005)
    assert "probe" in names(client)


def test_add_object_without_a_position_lands_in_the_placement_region(client):
    created = add(client)
    assert created["name"] not in DEFAULT_NAMES  # a free name, e.g. mug_2
    x, y, _ = created["position"]
    assert PLACEMENT_REGION["x"][0] <= x <= PLACEMENT_REGION["x"][1]
    assert PLACEMENT_REGION["y"][0] <= y <= PLACEMENT_REGION["y"][1]
    assert len(names(client)) == len(DEFAULT_NAMES) + 1


def test_add_object_by_urdf_path(client):
    response = client.post("/api/scene/objects", json={"kind": URDF_KIND, "position": [0.5, 0.2, 0.2]})
    assert response.status_code == 201, response.text
    assert response.json()["kind"] == URDF_KIND
    assert response.json()["position"][2] == pytest.approx(0.2, abs=1e-6)


def test_add_unknown_kind_is_422_listing_the_library(client):
    response = client.post("/api/scene/objects", json={"kind": "spaceship"})
    assert response.status_code == 422
    assert "spaceship" in response.json()["detail"] and SOME_KIND in response.json()["detail"]
    assert names(client) == DEFAULT_NAMES


def test_add_with_a_taken_name_is_409(client):
    response = client.post("/api/scene/objects", json={"kind": SOME_KIND, "name": DEFAULT_NAMES[0]})
    assert response.status_code == 409
    assert names(client) == DEFAULT_NAMES


@pytest.mark.parametrize("position", [[0.4], [0.4, 0.1, 0.2, 0.3], [5.0, 0.0], [0.4, 0.0, -1.0]])
def test_add_at_a_bad_position_is_422_and_adds_nothing(client, position):
    response = client.post("/api/scene/objects",
                           json={"kind": SOME_KIND, "name": "bad", "position": position})
    assert response.status_code == 422
    assert "bad" not in names(client)


def test_delete_object_then_it_is_unknown(client):
    victim = DEFAULT_NAMES[0]
    assert client.delete(f"/api/scene/objects/{victim}").status_code == 204
    assert victim not in names(client)
    response = client.delete(f"/api/scene/objects/{victim}")
    assert response.status_code == 404
    assert victim in response.json()["detail"] and DEFAULT_NAMES[1] in response.json()["detail"]


def test_set_pose_with_yaw_places_the_object(client):
    name = DEFAULT_NAMES[0]
    response = client.put(f"/api/scene/objects/{name}/pose", json={"position": [0.5, -0.1], "yaw": 1.0})
    assert response.status_code == 200, response.text
    moved = response.json()
    np.testing.assert_allclose(moved["position"][:2], [0.5, -0.1], atol=1e-6)
    assert moved["yaw"] == pytest.approx(1.0, abs=1e-6)
    listed = {o["name"]: o for o in client.get("/api/scene/objects").json()}[name]
    np.testing.assert_allclose(listed["position"][:2], [0.5, -0.1], atol=0.01)


def test_set_pose_with_a_quaternion(client):
    name = DEFAULT_NAMES[0]
    half = 0.25  # a 0.5 rad turn about z
    quat = [0.0, 0.0, math.sin(half), math.cos(half)]
    response = client.put(f"/api/scene/objects/{name}/pose", json={"position": [0.45, 0.1, 0.1],
                                                                   "orientation": quat})
    assert response.status_code == 200, response.text
    assert abs(np.dot(response.json()["orientation"], quat)) > 1 - 1e-6


@pytest.mark.parametrize("body", [
    {"position": [0.5, 0.0], "yaw": 0.1, "orientation": [0, 0, 0, 1]},
    {"position": [0.5, float("nan")]},
    {"position": [0.5, 0.0], "orientation": [0, 0, 0, 0]},
    {"position": [3.0, 0.0]},
])
def test_bad_pose_is_422(client, body):
    name = DEFAULT_NAMES[0]
    before = {o["name"]: o for o in client.get("/api/scene/objects").json()}[name]["position"]
    response = client.put(f"/api/scene/objects/{name}/pose", **raw_json(body))
    assert response.status_code == 422
    after = {o["name"]: o for o in client.get("/api/scene/objects").json()}[name]["position"]
    np.testing.assert_allclose(after, before, atol=0.005)


def test_pose_of_an_unknown_object_is_404(client):
    response = client.put("/api/scene/objects/ghost/pose", json={"position": [0.5, 0.0]})
    assert response.status_code == 404
    assert "ghost" in response.json()["detail"] and DEFAULT_NAMES[0] in response.json()["detail"]


def test_randomize_is_reproducible_with_a_seed_and_stays_in_the_ranges(client):
    name = DEFAULT_NAMES[0]
    body = {"x_range": [0.4, 0.5], "y_range": [-0.1, 0.0], "yaw_range": [0.0, 1.0], "seed": 7}
    first = client.post(f"/api/scene/objects/{name}/randomize", json=body).json()
    second = client.post(f"/api/scene/objects/{name}/randomize", json=body).json()
    other = client.post(f"/api/scene/objects/{name}/randomize", json={**body, "seed": 8}).json()
    np.testing.assert_allclose(first["position"], second["position"], atol=1e-9)
    assert first["yaw"] == pytest.approx(second["yaw"], abs=1e-9)
    assert np.linalg.norm(np.subtract(first["position"][:2], other["position"][:2])) > 1e-4
    for placed in (first, other):
        assert 0.4 <= placed["position"][0] <= 0.5 and -0.1 <= placed["position"][1] <= 0.0
        assert 0.0 <= placed["yaw"] <= 1.0


def test_randomize_without_a_body_uses_the_placement_region(client):
    response = client.post(f"/api/scene/objects/{DEFAULT_NAMES[0]}/randomize")
    assert response.status_code == 200
    x, y, _ = response.json()["position"]
    assert PLACEMENT_REGION["x"][0] <= x <= PLACEMENT_REGION["x"][1]
    assert PLACEMENT_REGION["y"][0] <= y <= PLACEMENT_REGION["y"][1]


@pytest.mark.parametrize("body", [{"x_range": [0.5, 0.4]}, {"yaw_range": [0.0]}, {"seed": -1},
                                  {"x_range": [0.4, float("inf")]}])
def test_randomize_with_bad_ranges_is_422(client, body):
    response = client.post(f"/api/scene/objects/{DEFAULT_NAMES[0]}/randomize", **raw_json(body))
    assert response.status_code == 422


def test_randomize_an_unknown_object_is_404(client):
    assert client.post("/api/scene/objects/ghost/randomize").status_code == 404


@pytest.mark.parametrize("preset", list(PRESETS))
def test_reset_places_the_preset(client, preset):
    response = client.post("/api/scene/reset", json={"preset": preset})
    assert response.status_code == 200, response.text
    expected = [entry[0] for entry in PRESETS[preset]]
    assert [o["name"] for o in response.json()] == expected
    assert names(client) == expected


def test_reset_to_an_unknown_preset_is_422_and_keeps_the_scene(client):
    response = client.post("/api/scene/reset", json={"preset": "moon"})
    assert response.status_code == 422 and "default" in response.json()["detail"]
    assert names(client) == DEFAULT_NAMES


def test_the_fixtures_and_an_object_off_the_table_are_reported(client, ready_robot):
    fixtures = {f["name"]: f for f in client.get("/api/scene/fixtures").json()}
    assert set(fixtures) == {"table", "bin"}
    table, tray = fixtures["table"], fixtures["bin"]
    assert table["aabb_max"][2] == pytest.approx(TABLE_TOP, abs=1e-3)
    bx, by, _ = ready_robot.bin_center
    assert tray["aabb_min"][0] < bx < tray["aabb_max"][0] and tray["aabb_min"][1] < by < tray["aabb_max"][1]
    name = client.get("/api/scene/objects").json()[0]["name"]
    assert not client.get("/api/scene/objects").json()[0]["off_table"]
    ready_robot.set_object_pose(name, (1.4, 0.0, 0.3))  # beyond the table's far edge: it falls
    ready_robot.wait(1.5)
    fallen = next(o for o in client.get("/api/scene/objects").json() if o["name"] == name)
    assert fallen["off_table"] and fallen["center"][2] < TABLE_TOP
    client.post("/api/scene/reset", json={"preset": "default"})


@pytest.mark.parametrize("name", ["a/b", "/", "..", ".", "tab\there", "bell\x07", "nul\x00"])
def test_a_name_that_cannot_be_in_the_objects_url_is_422_and_adds_nothing(client, name):
    """An object named "a/b" could not be deleted, posed or randomised afterwards (405)."""
    before = names(client)
    response = client.post("/api/scene/objects", json={"kind": SOME_KIND, "name": name})
    assert response.status_code == 422, response.text
    assert "name" in response.json()["detail"]
    assert names(client) == before


def test_a_name_with_other_url_characters_can_be_added_posed_and_deleted(client):
    from urllib.parse import quote

    name = "duck #2?x=1"
    assert client.post("/api/scene/objects", json={"kind": SOME_KIND, "name": name}).status_code == 201
    url = f"/api/scene/objects/{quote(name, safe='')}"
    assert client.put(f"{url}/pose", json={"position": [0.45, 0.1], "yaw": 0.3}).status_code == 200
    assert client.delete(url).status_code == 204
    assert name not in names(client)
