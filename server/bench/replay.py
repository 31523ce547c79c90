"""``cobot bench replay``: replaying a recorded pick-and-place with each controller.

Usage::

    cobot bench replay                  # 5 replays per controller
    cobot bench replay --runs 10 --json replay.json

An operator's demonstration of the lego brick (hover, pick, over the bin, place) is recorded on
the simulated Panda; then, for each controller, the scene is reset and the whole demonstration
replayed ``--runs`` times, step by step through the controller (its move, then its gripper
action), as the replay engine does. Reported per
controller (medians over the runs, the simulation in real time as for an operator): replay time
(wall clock, IK planning of each move included) and the part of it the arm spent moving or
gripping, success, and the tracking
error: how far the gripper's actual path strays from the path the controller means to follow
(the straight line for Cartesian, the joint-space interpolation mapped through forward kinematics
for Joint), max and mean over each move, in millimetres.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np
from tqdm import tqdm

from server.bench.common import machine_description, write_json
from server.controllers import Outcome, StepContext, StepTarget, default_registry
from server.controllers.motion import finish_step
from sim_backend.robot import Pose
from sim_backend.sim_panda import SimPanda, SimPandaConfig, top_down_orientation

OBJECT = "lego"
OBJECT_AT = ((0.52, 0.08), 0.5)


def record(robot: SimPanda, index: int, action: str) -> StepTarget:
    s = robot.get_state()
    return StepTarget(index, action, s.ee_pose.position, s.ee_pose.orientation, s.joint_positions,
                      s.gripper_width)


def demonstrate(robot: SimPanda) -> list[StepTarget]:
    (x, y, z), yaw = robot.get_object(OBJECT).top_down_grasp()
    down = top_down_orientation((yaw + math.pi / 2) % math.pi - math.pi / 2)
    bx, by, _ = robot.bin_center
    steps = []
    for pose, action in ((Pose((x, y, z + 0.25), down), "move"), (Pose((x, y, z), down), "pick"),
                         (Pose((bx, by, 0.25), top_down_orientation(0.0)), "move"),
                         (Pose((bx, by, 0.15), top_down_orientation(0.0)), "place")):
        robot.move_to_pose(pose)
        steps.append(record(robot, len(steps), action))
    return steps


def polyline_distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance of each point to the polyline through ``line`` (N x 3)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    denom = np.maximum((ab * ab).sum(axis=1), 1e-12)
    t = np.clip(((points[:, None, :] - a[None]) * ab[None]).sum(axis=2) / denom, 0, 1)
    nearest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - nearest, axis=2).min(axis=1)


def intended_path(robot: SimPanda, controller: str, start_q, start_pos, step: StepTarget) -> np.ndarray:
    if controller == "cartesian":
        return np.array([start_pos, step.ee_position])
    q0, q1 = np.asarray(start_q), np.asarray(step.joint_positions)
    return np.array([robot.forward_kinematics(q0 + s * (q1 - q0)).position for s in np.linspace(0, 1, 60)])


def replay_once(robot: SimPanda, steps: list[StepTarget], controller_name: str) -> dict:
    robot.open_gripper()
    robot.home()
    robot.set_object_pose(OBJECT, OBJECT_AT[0], yaw=OBJECT_AT[1])
    robot.wait(0.3)
    controller = default_registry().get(controller_name)
    errors_max, errors_mean = [], []
    motion_seconds, wall_start = 0.0, time.perf_counter()
    for step in steps:
        state = robot.get_state()
        context = StepContext(robot=robot, step=step, steps=steps)
        motion = controller.move(context)
        path = np.array([pos for _, pos in robot.last_motion_path()])  # the arm's, before the gripper acts
        result = finish_step(context, controller.name, motion)
        if result.outcome is not Outcome.SUCCEEDED:
            return {"success": False}
        motion_seconds += result.duration
        reference = intended_path(robot, controller_name, state.joint_positions, state.ee_pose.position, step)
        deviation = polyline_distance(path, reference)
        errors_max.append(float(deviation.max()))
        errors_mean.append(float(deviation.mean()))
    wall_seconds = time.perf_counter() - wall_start
    robot.wait(1.0)
    c = robot.get_object(OBJECT).center
    bx, by, _ = robot.bin_center
    in_bin = abs(c[0] - bx) < 0.13 and abs(c[1] - by) < 0.13 and c[2] < 0.08
    return {"success": in_bin, "motion_seconds": motion_seconds, "wall_seconds": wall_seconds,
            "tracking_max_mm": 1000 * max(errors_max),
            "tracking_mean_mm": 1000 * statistics.mean(errors_mean)}


def run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="cobot bench replay", description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error("--runs must be >= 1")
    results: dict = {"machine": machine_description(), "command": "cobot bench replay " + " ".join(argv)}
    with SimPanda(SimPandaConfig(realtime=True, scene_preset="empty")) as robot:
        robot.add_object(OBJECT, position=OBJECT_AT[0], yaw=OBJECT_AT[1])
        robot.wait(0.3)
        steps = demonstrate(robot)
        for controller in ("joint", "cartesian"):
            runs = [replay_once(robot, steps, controller)
                    for _ in tqdm(range(args.runs), desc=controller, leave=False)]
            ok = [r for r in runs if r["success"]]
            results[controller] = {
                "runs": len(runs), "succeeded": len(ok),
                **({key: statistics.median(r[key] for r in ok) for key in
                    ("motion_seconds", "wall_seconds", "tracking_max_mm", "tracking_mean_mm")} if ok else {}),
            }
    print(f"machine: {results['machine']}")
    for controller in ("joint", "cartesian"):
        r = results[controller]
        if not r.get("succeeded"):
            print(f"{controller}: 0 of {r['runs']} replays put the object in the bin")
            continue
        print(f"{controller}: {r['succeeded']}/{r['runs']} in the bin; replay {r['wall_seconds']:.2f} s "
              f"(of which motion {r['motion_seconds']:.2f} s, the rest IK planning); tracking error max "
              f"{r['tracking_max_mm']:.2f} mm, mean {r['tracking_mean_mm']:.3f} mm")
    write_json(args.json, results)
    return 0
