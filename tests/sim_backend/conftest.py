import pytest

from sim_backend.sim_panda import SimPanda, SimPandaConfig


@pytest.fixture(scope="module")
def sim() -> SimPanda:
    """One simulated Panda per test module, stepping as fast as it can."""
    robot = SimPanda(SimPandaConfig(realtime=False, scene_preset="empty", seed=7))
    robot.connect()
    try:
        yield robot
    finally:
        robot.disconnect()


@pytest.fixture
def robot(sim: SimPanda) -> SimPanda:
    """The module's robot, at the ready pose with the gripper open and the table cleared."""
    sim.stop()
    sim.reset_scene("empty")
    sim.open_gripper()
    sim.home()
    return sim
