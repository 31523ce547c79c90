"""``cobot bench grasp``: the paper's Table 1 protocol in simulation (seed 001, section 5).

Usage::

    cobot bench grasp                                  # 7 objects x 20 trials, three variants
    cobot bench grasp --objects duck,mug --trials 5 --iterations 300 --json grasp.json

For each object: one demonstration, recorded as an operator records it (hover over the object,
pick, over the bin, place: each step a snapshot of the robot and a wrist frame through the
recording service), a GraspNet trained for the pick step with the default config through the
training-run code a worker runs, then ``--trials`` trials, each with the object placed uniformly at
random inside the region the wrist camera sees at the hover pose and turned uniformly within
+-160 deg, replaying the whole demonstration through the replay engine; success = the object ends
in the bin. On the same placements, in the same command: the Smart grasp replay (the default for
pick steps), the plain Cartesian replay (baseline), and the Smart grasp replay with two other
library objects in view (clutter, the paper's Figure 6).

The simulated Panda runs in lockstep (simulated time passes only while the robot is waited on),
so results and simulated times do not depend on how fast this machine renders or infers; the
search-and-grasp time is simulated seconds from the start of the pick step (at the hover pose) to
the gripper closed. Seeded: the same arguments give the same placements.
"""

from __future__ import annotations

import argparse
import math
import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from server.bench.common import machine_description, write_json
from server.controllers import DEFAULT_CONTROLLERS, GraspModel, default_registry
from server.db.database import Database
from server.geometry import rotate_vector
from server.services import demonstrations as store
from server.services import training_runs as runs
from server.services.learning import GraspModels
from server.services.replay import ReplayEngine
from server.services.replays import ReplayService
from server.services.robot import RobotService
from sim_backend.robot import Pose
from sim_backend.sim_panda import SimPanda, SimPandaConfig, top_down_orientation

DEFAULT_OBJECTS = ("mug", "duck", "teddy", "jenga", "blob_purple", "blob_mauve", "blob_green")
DEMONSTRATED_AT = (0.5, 0.0)
"""Where the operator puts each object for its demonstration (x, y on the table, m)."""
HOVER_HEIGHT = 0.25
"""How far above the grasp point the operator hovers (the camera centres on the table there)."""
MAX_TURN = math.radians(160)
VIEW_MARGIN_PX = 40
"""Placements keep the object's centre this far inside the area map cells are centred on."""


def in_bin(robot: SimPanda, name: str) -> bool:
    c = robot.get_object(name).center
    bx, by, _ = robot.bin_center
    return abs(c[0] - bx) < 0.13 and abs(c[1] - by) < 0.13 and c[2] < 0.08


@dataclass
class Workcell:
    """The product's services over a simulated Panda in lockstep and a SQLite database."""

    robot: SimPanda
    database: Database
    service: RobotService
    replays: ReplayService

    @classmethod
    def open(cls, data_dir: Path) -> Workcell:
        robot = SimPanda(SimPandaConfig(realtime=False, lockstep=True, scene_preset="empty"))
        robot.connect()
        database = Database.open(f"sqlite:///{data_dir / 'bench.db'}")
        service = RobotService(robot, camera_fps=15)
        models = GraspModels()

        def latest_model(step_id: int) -> GraspModel | None:
            with database.read_session() as session:
                loaded = models.latest(session, step_id)
            return None if loaded is None else loaded.for_controller()

        engine = ReplayEngine(service, default_registry(latest_model), defaults=DEFAULT_CONTROLLERS)
        return cls(robot, database, service, ReplayService(database, engine))

    def close(self) -> None:
        self.service.close()
        self.robot.disconnect()
        self.database.dispose()

    # -- as an operator does it ----------------------------------------------------------

    def record(self, demonstration_id: int, action: str) -> int:
        """Record the robot as it stands (snapshot and wrist frame), then grip as the recording
        endpoint does; the step's id."""
        state, rgb = self.service.capture_still()
        with self.database.session() as session:
            step = store.add_step(session, demonstration_id, action, store.Snapshot.of(state, rgb))
            step_id = step.id
        if action == "pick":
            self.robot.close_gripper()
        elif action == "place":
            self.robot.open_gripper()
        return step_id

    def demonstrate(self, name: str) -> tuple[int, int, Pose]:
        """Hover over the object, pick it, carry it over the bin and place it: (demonstration
        id, pick step id, hover pose)."""
        robot = self.robot
        (x, y, z), yaw = robot.get_object(name).top_down_grasp()
        down = top_down_orientation((yaw + math.pi / 2) % math.pi - math.pi / 2)
        bx, by, _ = robot.bin_center
        with self.database.session() as session:
            demonstration_id = store.create_demonstration(session, f"bench {name}").id
        pick_id = None
        hover = Pose((x, y, z + HOVER_HEIGHT), down)
        for pose, action in ((hover, "move"), (Pose((x, y, z), down), "pick"),
                             (Pose((bx, by, 0.25), top_down_orientation(0.0)), "move"),
                             (Pose((bx, by, 0.15), top_down_orientation(0.0)), "place")):
            moved = robot.move_to_pose(pose)
            if not moved.completed:
                raise RuntimeError(f"demonstration of {name}: the move to {action} {moved.status.value}")
            step_id = self.record(demonstration_id, action)
            pick_id = step_id if action == "pick" else pick_id
        if not in_bin(robot, name):
            raise RuntimeError(f"demonstration of {name}: the object did not end in the bin")
        return demonstration_id, pick_id, hover

    def train(self, pick_id: int, config: dict | None = None) -> dict:
        """A training run for the pick step, executed here by the code a worker runs."""
        with self.database.session() as session:
            run_id = runs.create_run(session, pick_id, config).id
        started = time.perf_counter()
        status = runs.execute_run(self.database.url, run_id, worker_id="bench")
        with self.database.session() as session:
            run = runs.get_run(session, run_id)
            return {"status": status, "wall_s": time.perf_counter() - started,
                    "metrics": dict(run.metrics or {}),
                    "iterations": run.iteration}

    def replay(self, demonstration_id: int, controllers: dict[int, str] | None = None) -> list[dict]:
        run = self.replays.start(demonstration_id, controllers=controllers)
        finished = self.replays.engine.wait(timeout=600)
        if finished is None:
            self.replays.engine.stop()
            raise RuntimeError(f"replay {run.run_id} did not finish in 600 s")
        return finished.results


def view_offsets(rng: np.random.Generator, n: int, frame: tuple[int, int] = (640, 480),
                 metres_per_px: float = 0.00049) -> np.ndarray:
    """``n`` placements (dx, dy in the hover pose's end-effector frame, m) uniformly inside the
    part of the hover view whose windows the network scores: image right = EE +y, down = EE -x."""
    width, height = frame
    half_x, half_y = width / 2 - 64 - VIEW_MARGIN_PX, height / 2 - 64 - VIEW_MARGIN_PX
    px = rng.uniform(-half_x, half_x, n)
    py = rng.uniform(-half_y, half_y, n)
    return np.stack([-py * metres_per_px, px * metres_per_px], 1)


def metres_per_pixel(robot: SimPanda) -> float:
    spec = robot.config.camera
    return 2 * spec.convergence_distance * math.tan(math.radians(spec.vertical_fov_deg) / 2) / spec.height


@dataclass(frozen=True)
class Placement:
    x: float
    y: float
    yaw: float
    clutter: tuple[tuple[str, float, float, float], ...] = ()


def placements(robot: SimPanda, name: str, hover: Pose, trials: int, seed: int,
               clutter_from: tuple[str, ...]) -> list[Placement]:
    """Seeded placements of ``name`` around the demonstration (in view at the hover pose), each
    with two clutter objects elsewhere in view, 9 cm or more from it and from each other."""
    rng = np.random.default_rng(seed)
    base_yaw = robot.get_object(name).yaw
    quat = np.asarray(hover.orientation)
    # the EE's x and y axes in the base frame (top-down gripper: in the table plane)
    x_axis = rotate_vector(quat, (1.0, 0.0, 0.0))[:2]
    y_axis = rotate_vector(quat, (0.0, 1.0, 0.0))[:2]
    centre = np.array(DEMONSTRATED_AT)
    scale = metres_per_pixel(robot)
    result = []
    for _ in range(trials):
        dx, dy = view_offsets(rng, 1, metres_per_px=scale)[0]
        at = centre + dx * x_axis + dy * y_axis
        yaw = base_yaw + rng.uniform(-MAX_TURN, MAX_TURN)
        others: list[tuple[str, float, float, float]] = []
        taken = [at]
        for other in rng.choice(clutter_from, size=2, replace=False):
            for _ in range(200):
                ox, oy = view_offsets(rng, 1, metres_per_px=scale)[0]
                spot = centre + ox * x_axis + oy * y_axis
                if all(np.linalg.norm(spot - t) >= 0.09 for t in taken):
                    break
            taken.append(spot)
            others.append((str(other), float(spot[0]), float(spot[1]), float(rng.uniform(-math.pi, math.pi))))
        result.append(Placement(float(at[0]), float(at[1]), float(yaw), tuple(others)))
    return result


def run_trial(cell: Workcell, name: str, demonstration_id: int, pick_id: int, placement: Placement,
              variant: str) -> dict:
    robot = cell.robot
    robot.open_gripper()
    robot.home()
    clutter = placement.clutter if variant == "clutter" else ()
    for other, x, y, yaw in clutter:
        robot.add_object(other, name=f"clutter_{other}", position=(x, y), yaw=yaw)
    robot.set_object_pose(name, (placement.x, placement.y), yaw=placement.yaw)
    robot.wait(0.5)
    overrides = {pick_id: "cartesian"} if variant == "cartesian" else None
    started = time.perf_counter()
    results = cell.replay(demonstration_id, overrides)
    robot.wait(1.0)
    success = in_bin(robot, name)
    for other, *_ in clutter:
        robot.remove_object(f"clutter_{other}")
    pick = next((r for r in results if r["action"] == "pick"), None)
    details = (pick or {}).get("details") or {}
    servo = details.get("servo") or {}
    return {"success": success, "wall_s": time.perf_counter() - started,
            "pick_outcome": pick["outcome"] if pick else None,
            "pick_controller": pick["controller"] if pick else None,
            "held": pick.get("holding_object") if pick else None,
            "refused_places": details.get("refused_places", []), "clearance": details.get("clearance"),
            "search_and_grasp_s": details.get("search_and_grasp_s"),
            "servo_iterations": servo.get("iterations"), "servo_status": servo.get("status"),
            "error": next((r["error"] for r in results if r["error"]), None)}


VARIANTS = ("smart", "cartesian", "clutter")


def summarise(trials: list[dict]) -> dict:
    ok = [t for t in trials if t["success"]]
    times = [t["search_and_grasp_s"] for t in trials if t["search_and_grasp_s"] is not None]
    iterations = [t["servo_iterations"] for t in trials if t["servo_iterations"] is not None]
    return {"trials": len(trials), "succeeded": len(ok),
            "success_rate": len(ok) / len(trials) if trials else 0.0,
            "mean_search_and_grasp_s": statistics.mean(times) if times else None,
            "mean_servo_iterations": statistics.mean(iterations) if iterations else None}


def run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="cobot bench grasp", description=__doc__.split("\n\n")[0])
    parser.add_argument("--objects", default=",".join(DEFAULT_OBJECTS),
                        help="comma-separated library objects (see GET /api/scene/library); "
                        "'heldout': the held-out set, never tuned on")
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--iterations", type=int, help="training iterations (default: the default config's)")
    parser.add_argument("--variants", default=",".join(VARIANTS), help=f"any of {', '.join(VARIANTS)}")
    parser.add_argument("--json", help="also write the results to this file")
    parser.add_argument("--markdown", help="also write the table to this file")
    args = parser.parse_args(argv)
    from sim_backend.scene import HELD_OUT_OBJECTS

    objects = tuple(name for o in args.objects.split(",") if o
                    for name in (HELD_OUT_OBJECTS if o == "heldout" else (o,)))
    variants = tuple(v for v in args.variants.split(",") if v)
    if args.trials < 1 or not objects or not set(variants) <= set(VARIANTS):
        parser.error(f"need --trials >= 1, at least one object and variants among {', '.join(VARIANTS)}")
    from sim_backend.scene import OBJECT_LIBRARY

    unknown = [o for o in objects if o not in OBJECT_LIBRARY]
    if unknown:
        parser.error(f"unknown objects {unknown}: use {', '.join(OBJECT_LIBRARY)}")
    config = {"iterations": args.iterations} if args.iterations else None
    results: dict = {"machine": machine_description(), "command": "cobot bench grasp " + " ".join(argv),
                     "trials": args.trials, "seed": args.seed, "training_config": config or "defaults",
                     "objects": {}}
    with tempfile.TemporaryDirectory(prefix="cobot-bench-grasp-") as data_dir:
        cell = Workcell.open(Path(data_dir))
        try:
            bar = tqdm(total=len(objects) * args.trials * len(variants), desc="grasp trials", unit="trial")
            for index, name in enumerate(objects):
                for info in cell.robot.list_objects():
                    cell.robot.remove_object(info.name)
                cell.robot.home()
                cell.robot.add_object(name, name=name, position=DEMONSTRATED_AT, yaw=0.0)
                cell.robot.wait(0.5)
                demonstration_id, pick_id, hover = cell.demonstrate(name)
                bar.set_postfix_str(f"training {name}")
                training = cell.train(pick_id, config)
                cell.robot.open_gripper()
                cell.robot.home()
                cell.robot.set_object_pose(name, DEMONSTRATED_AT, yaw=0.0)
                chosen = placements(cell.robot, name, hover, args.trials, args.seed * 1000 + index,
                                    tuple(o for o in DEFAULT_OBJECTS if o != name))
                entry = {"training": training, "placements": [p.__dict__ for p in chosen]}
                for variant in variants:
                    trials = []
                    for placement in chosen:
                        bar.set_postfix_str(f"{name} {variant}")
                        trials.append(run_trial(cell, name, demonstration_id, pick_id, placement, variant))
                        bar.update(1)
                    entry[variant] = {**summarise(trials), "runs": trials}
                results["objects"][name] = entry
                write_json(args.json, results)  # so far: a run cut short keeps what it measured
            bar.close()
        finally:
            cell.close()
    results["average"] = {variant: statistics.mean(results["objects"][o][variant]["success_rate"]
                                                   for o in objects)
                          for variant in variants}
    table = markdown_table(results, objects, variants)
    print(f"machine: {results['machine']}")
    print(table)
    write_json(args.json, results)
    if args.markdown:
        Path(args.markdown).write_text(table + "\n")
    return 0


def markdown_table(results: dict, objects: tuple[str, ...], variants: tuple[str, ...]) -> str:
    header = "| object | " + " | ".join(
        f"{v}: success | {v}: search+grasp (sim s) | {v}: servo iterations"
        if v != "cartesian" else "cartesian: success"
        for v in variants) + " |"
    rule = "|" + "---|" * (1 + sum(3 if v != "cartesian" else 1 for v in variants))
    lines = [header, rule]
    fmt = lambda v: "–" if v is None else f"{v:.2f}"  # noqa: E731
    for name in objects:
        cells = []
        for v in variants:
            s = results["objects"][name][v]
            cells.append(f"{s['succeeded']}/{s['trials']}")
            if v != "cartesian":
                cells += [fmt(s["mean_search_and_grasp_s"]), fmt(s["mean_servo_iterations"])]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    average = results["average"]
    cells = []
    for v in variants:
        cells.append(f"**{100 * average[v]:.1f} %**")
        if v != "cartesian":
            cells += ["", ""]
    lines.append("| average | " + " | ".join(cells) + " |")
    return "\n".join(lines)
