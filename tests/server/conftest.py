"""Fixtures for the HTTP API tests: one real simulated Panda per test module (stepping as fast as
it can), an app built around it, and a reset to the ready pose and default scene before a test."""

from __future__ import annotations

import warnings

import pytest

from server.core.config import Settings
from server.main import create_app
from sim_backend.sim_panda import SimPanda, SimPandaConfig

with warnings.catch_warnings():  # starlette nags about httpx vs httpx2 at import
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient


@pytest.fixture(scope="module")
def robot():
    sim = SimPanda(SimPandaConfig(realtime=False, scene_preset="default", seed=0))
    sim.connect()
    try:
        yield sim
    finally:
        sim.disconnect()


@pytest.fixture(scope="module")
def test_settings(tmp_path_factory) -> Settings:
    return Settings(data_dir=tmp_path_factory.mktemp("cobot-data"), camera_fps=15, realtime=False,
                    scene_preset="default", api_token=None)


@pytest.fixture(scope="module")
def app(robot, test_settings):
    return create_app(test_settings, robot=robot)


@pytest.fixture(scope="module")
def client(app):
    with TestClient(app) as test_client:
        yield test_client


@pytest.fixture
def service(app, client):
    return app.state.robot_service


@pytest.fixture
def ready_robot(robot, service):
    """The robot idle at the ready pose with the gripper open, in the default scene."""
    service.stop()
    robot.open_gripper()
    robot.home()
    robot.reset_scene("default")
    return robot
