import pytest

from sim_backend.sim_panda import SimPanda, SimPandaConfig


@pytest.fixture(scope="module")
def sim():
    robot = SimPanda(SimPandaConfig(realtime=False, scene_preset="empty", seed=3))
    robot.connect()
    try:
        yield robot
    finally:
        robot.disconnect()
