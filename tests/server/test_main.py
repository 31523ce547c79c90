"""The application factory: who connects and disconnects the robot, OpenAPI, error bodies."""

from __future__ import annotations

import time

import pytest
from fastapi.testclient import TestClient

from server.main import create_app

ENDPOINTS = {
    ("get", "/api/health"), ("get", "/api/robot/state"), ("get", "/api/robot/motion"),
    ("post", "/api/robot/jog"), ("post", "/api/robot/move/joints"), ("post", "/api/robot/move/pose"),
    ("post", "/api/robot/home"), ("post", "/api/robot/gripper"), ("post", "/api/robot/stop"),
    ("get", "/api/camera/frame"), ("get", "/api/camera/stream"),
    ("get", "/api/scene/objects"), ("post", "/api/scene/objects"), ("get", "/api/scene/library"),
    ("delete", "/api/scene/objects/{name}"), ("put", "/api/scene/objects/{name}/pose"),
    ("post", "/api/scene/objects/{name}/randomize"), ("post", "/api/scene/reset"),
}


def test_creating_the_app_connects_nothing(test_settings):
    app = create_app(test_settings.model_copy(update={"realtime": False}))
    assert not hasattr(app.state, "robot_service")


def test_an_app_connects_and_disconnects_the_robot_it_created(test_settings):
    app = create_app(test_settings.model_copy(update={"realtime": False}))
    with TestClient(app) as client:
        robot = app.state.robot_service.robot
        assert client.get("/api/health").json()["robot_connected"] is True
        assert robot.connected
        # The camera renderer is started in the background, before anyone asks for a frame.
        deadline = time.monotonic() + 20
        while client.get("/api/health").json()["renderer"] is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert client.get("/api/health").json()["renderer"] in ("egl", "tiny")
        assert app.state.robot_service.camera.frames_rendered == 0
    assert not robot.connected


def test_a_robot_passed_in_stays_connected_after_shutdown(robot, test_settings):
    app = create_app(test_settings, robot=robot)
    with TestClient(app) as client:
        response = client.get("/api/robot/motion")
        assert response.status_code == 404 and "no motion" in response.json()["detail"]
    assert robot.connected


def test_openapi_documents_every_endpoint(client):
    assert client.get("/docs").status_code == 200
    paths = client.get("/openapi.json").json()["paths"]
    documented = {(method, path) for path, item in paths.items() for method in item}
    assert ENDPOINTS <= documented


def test_unknown_route_is_a_json_404(client):
    response = client.get("/api/nothing-here")
    assert response.status_code == 404 and "detail" in response.json()


def test_create_app_refuses_default_controllers_that_do_not_exist(robot, tmp_path):
    from server.core.config import Settings
    from server.main import create_app

    settings = Settings(data_dir=tmp_path, realtime=False,
                        default_controllers={"move": "joint", "pick": "telepathy", "place": "joint"})
    with pytest.raises(ValueError, match="telepathy"):
        create_app(settings, robot=robot)
