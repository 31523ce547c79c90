"""RobotService's motion bookkeeping on a real simulated Panda (on the wall clock, so that a test
can act while a motion is being planned or is running)."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from server.services.robot import RobotService
from sim_backend.kinematics import READY_POSE
from sim_backend.robot import MotionRefused, RobotBusy
from sim_backend.sim_panda import SimPanda, SimPandaConfig

FAR = list(READY_POSE + np.array([-0.8, 0.3, 0.0, 0.3, 0.0, 0.0, 0.5]))


@pytest.fixture(scope="module")
def realtime_robot():
    sim = SimPanda(SimPandaConfig(realtime=True, scene_preset="empty"))
    sim.connect()
    try:
        yield sim
    finally:
        sim.disconnect()


@pytest.fixture
def service(realtime_robot):
    svc = RobotService(realtime_robot, camera_fps=10)
    realtime_robot.home()
    yield svc
    svc.close()


def start_blocking_pose_move(service) -> threading.Thread:
    """A Cartesian move in a thread; planning its line takes ~100 ms of IK."""
    thread = threading.Thread(target=lambda: service.move_pose((0.6, 0.3, 0.1), None, 0.3, wait=True))
    thread.start()
    time.sleep(0.01)
    return thread


def test_stop_while_a_motion_is_planned_means_it_never_runs(service):
    start = np.array(service.state().joint_positions)
    thread = start_blocking_pose_move(service)
    interrupted = service.stop()
    thread.join(timeout=10)
    assert interrupted is not None and interrupted.status == "stopped"
    service.robot.wait(0.3)
    assert np.max(np.abs(np.array(service.state().joint_positions) - start)) < 1e-3


def test_a_motion_that_is_still_planning_makes_the_robot_busy(service):
    thread = start_blocking_pose_move(service)
    try:
        with pytest.raises(RobotBusy):
            service.move_joints(FAR, 1.0, wait=False)
    finally:
        service.stop()
        thread.join(timeout=10)


def test_non_blocking_motion_returns_once_the_robot_moves(service):
    record = service.move_joints(FAR, 0.5, wait=False)
    assert record.status == "running" and service.robot.is_moving
    assert service.last_motion is record
    service.stop()
    assert record.status == "stopped"
    assert not service.robot.is_moving


def test_non_blocking_refusal_is_raised_not_accepted(service):
    with pytest.raises(MotionRefused):
        service.move_joints([float("nan")] * 7, 1.0, wait=False)
    assert service.last_motion.status == "refused"
    # and the robot takes the next motion
    record = service.move_joints(FAR, 0.5, wait=False)
    assert record.status == "running"
    service.stop()
