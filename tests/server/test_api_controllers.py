"""The controllers API: every controller a step can name, what it does, the actions it runs and
those it runs by default; the vocabulary it comes from agrees with the controllers' registry."""

from __future__ import annotations

from server.controllers import default_registry
from server.core.vocabulary import ACTIONS, CONTROLLER_ACTIONS, CONTROLLER_NAMES, DEFAULT_CONTROLLERS


def test_the_controllers_are_listed_with_their_actions_defaults_and_descriptions(client):
    response = client.get("/api/controllers")
    assert response.status_code == 200, response.text
    listed = response.json()
    assert [c["name"] for c in listed] == ["joint", "cartesian", "smart_grasp"]
    by_name = {c["name"]: c for c in listed}
    assert by_name["smart_grasp"]["actions"] == ["pick"]
    assert by_name["joint"]["actions"] == by_name["cartesian"]["actions"] == ["move", "pick", "place"]
    assert by_name["joint"]["default_for"] == ["move"]
    assert by_name["cartesian"]["default_for"] == ["place"]
    assert by_name["smart_grasp"]["default_for"] == ["pick"]
    assert all(c["description"] for c in listed)
    assert client.get("/api/controllers/defaults").json() == {"move": "joint", "pick": "smart_grasp",
                                                              "place": "cartesian"}


def test_the_defaults_listed_are_those_of_the_settings(app_factory):
    _, client = app_factory(default_controllers={"move": "cartesian", "pick": "cartesian", "place": "joint"})
    by_name = {c["name"]: c for c in client.get("/api/controllers").json()}
    assert by_name["cartesian"]["default_for"] == ["move", "pick"]
    assert by_name["joint"]["default_for"] == ["place"]
    assert by_name["smart_grasp"]["default_for"] == []


def test_the_vocabulary_names_exactly_the_registered_controllers():
    registry = default_registry()
    assert sorted(CONTROLLER_NAMES) == registry.names()
    assert set(DEFAULT_CONTROLLERS) == set(ACTIONS)
    for action, name in DEFAULT_CONTROLLERS.items():
        assert action in CONTROLLER_ACTIONS[name], (action, name)
    for name in registry.names():  # what a step may name is what the controller declares it runs
        assert tuple(registry.get(name).needs.actions) == tuple(CONTROLLER_ACTIONS[name]), name


def test_a_step_cannot_name_a_controller_for_an_action_it_does_not_run(client, ready_robot):
    demo = client.post("/api/demonstrations", json={"name": "controllers"}).json()
    step = client.post(f"/api/demonstrations/{demo['id']}/steps", json={"action": "move"}).json()
    url = f"/api/demonstrations/{demo['id']}/steps/{step['id']}"
    refused = client.patch(url, json={"controller": "smart_grasp"})
    assert refused.status_code == 422 and "only runs pick steps" in refused.json()["detail"]
    assert client.patch(url, json={"controller": "cartesian"}).json()["controller"] == "cartesian"
