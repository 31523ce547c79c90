"""``cobot bench sim``: wrist-camera render time, physics rate, and real time under streaming.

Usage::

    cobot bench sim                      # all three measurements, a few minutes on 2 cores
    cobot bench sim --frames 20 --stream-seconds 20 --json sim.json

Measures, on this machine:

1. render: wall time of one wrist-camera frame (render process round trip, RGB only) at 640x480
   and at 320x240 while the physics runs in real time: median and 90th percentile of ``--frames``.
2. physics: physics steps per second in benchmark mode (as fast as possible), with the robot
   holding still and with the robot making joint moves back and forth (three objects resting on
   the table), as medians of 1-second windows.
3. stream: the camera streamed (render + JPEG encode, as the MJPEG endpoint does) at
   ``--fps`` for ``--stream-seconds`` while the robot moves back and forth in real time: achieved
   frame rate and real-time factor (simulated seconds per wall second), medians of 1-second
   windows. Target: at least 10 fps at 640x480 with a real-time factor of 1.0.
"""

from __future__ import annotations

import argparse
import logging
import statistics
import sys
import threading
import time
from collections.abc import Callable

import numpy as np
from tqdm import tqdm

from server.bench.common import machine_description, write_json
from server.services.camera import CameraStream
from sim_backend.robot import Pose, RobotError
from sim_backend.sim_panda import SimPanda, SimPandaConfig, top_down_orientation

log = logging.getLogger(__name__)

HOVER = Pose((0.5, 0.05, 0.33), top_down_orientation(0.0))
SWEEP = [Pose((0.42, -0.12, 0.25), top_down_orientation(-0.6)),
         Pose((0.62, 0.22, 0.35), top_down_orientation(0.8))]


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


class Sweeper:
    """Moves the robot back and forth in a thread until stopped: straight Cartesian lines
    between two poses (IK planned for each), or ``joint=True``: joint moves between the two
    configurations (no planning, so the physics has the CPU to itself)."""

    def __init__(self, robot: SimPanda, joint: bool = False) -> None:
        self.robot = robot
        self.joint_targets = [robot.plan_cartesian(pose)[0][-1] for pose in SWEEP] if joint else None
        self.done = threading.Event()
        self.moves = 0
        self.thread = threading.Thread(target=self._run, name="bench-sweep", daemon=True)

    def _run(self) -> None:
        i = 0
        while not self.done.is_set():
            try:
                if self.joint_targets is not None:
                    self.robot.move_to_joints(self.joint_targets[i % 2])
                else:
                    self.robot.move_to_pose(SWEEP[i % 2])
            except RobotError:
                if self.done.is_set():
                    return
                raise
            self.moves += 1
            i += 1

    def __enter__(self) -> Sweeper:
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.done.set()
        self.robot.stop()
        self.thread.join(timeout=10)


def windows(seconds: float, sample: Callable[[], tuple[float, ...]], label: str) -> list[tuple[float, ...]]:
    """Rates over consecutive 1-second wall windows: (d value / d wall) per counter."""
    rates = []
    previous_wall, previous = time.perf_counter(), sample()
    for _ in tqdm(range(int(seconds)), desc=label, unit="s", leave=False):
        time.sleep(1.0)
        wall, current = time.perf_counter(), sample()
        rates.append(tuple((c - p) / (wall - previous_wall) for c, p in zip(current, previous, strict=True)))
        previous_wall, previous = wall, current
    return rates


def bench_render(frames: int, renderer: str) -> dict:
    results = {}
    with SimPanda(SimPandaConfig(realtime=True, scene_preset="default", renderer=renderer)) as robot:
        robot.move_to_pose(HOVER)
        robot.start_renderer()
        results["renderer"] = robot.renderer_name
        for width, height in ((640, 480), (320, 240)):
            for _ in range(3):  # warm-up: first frames load meshes and textures
                robot.capture_frame(include_depth=False, width=width, height=height)
            times = []
            for _ in tqdm(range(frames), desc=f"render {width}x{height}", unit="frame", leave=False):
                start = time.perf_counter()
                robot.capture_frame(include_depth=False, width=width, height=height)
                times.append(time.perf_counter() - start)
            results[f"{width}x{height}"] = {
                "median_ms": 1000 * statistics.median(times),
                "p90_ms": 1000 * percentile(times, 90),
                "frames": frames,
            }
    return results


def bench_physics(seconds: float) -> dict:
    with SimPanda(SimPandaConfig(realtime=False, scene_preset="default")) as robot:
        steps = lambda: (float(robot.stats()["steps"]),)  # noqa: E731
        idle = [r[0] for r in windows(seconds, steps, "physics, holding")]
        with Sweeper(robot, joint=True) as sweeper:
            moving = [r[0] for r in windows(seconds, steps, "physics, moving")]
        return {
            "holding_steps_per_s": statistics.median(idle),
            "moving_steps_per_s": statistics.median(moving),
            "real_time_factor_moving": statistics.median(moving) * robot.config.time_step,
            "windows": len(idle),
            "moves": sweeper.moves,
        }


def bench_stream(seconds: float, fps: int, width: int, height: int, renderer: str) -> dict:
    config = SimPandaConfig(realtime=True, scene_preset="default", renderer=renderer)
    config.camera = type(config.camera)(width=width, height=height)
    with SimPanda(config) as robot:
        robot.move_to_pose(HOVER)
        robot.start_renderer()
        stream = CameraStream(robot, fps=fps)
        stop = threading.Event()

        def consume() -> None:
            with stream.consumer():
                last = None
                while not stop.is_set():
                    frame = stream.frame()
                    if frame is last:
                        time.sleep(0.001)
                    last = frame

        consumer = threading.Thread(target=consume, name="bench-consumer", daemon=True)
        try:
            with Sweeper(robot) as sweeper:
                consumer.start()
                time.sleep(1.0)  # let the stream reach its pace
                sample = lambda: (float(stream.frames_rendered), robot.stats()["sim_time"])  # noqa: E731
                rates = windows(seconds, sample, f"stream {width}x{height} @ {fps} fps")
        finally:
            stop.set()
            consumer.join(timeout=10)
            stream.close()
        return {
            "target_fps": fps,
            "fps_median": statistics.median(r[0] for r in rates),
            "fps_min": min(r[0] for r in rates),
            "real_time_factor_median": statistics.median(r[1] for r in rates),
            "real_time_factor_min": min(r[1] for r in rates),
            "lag_resets": robot.stats()["lag_resets"],
            "windows": len(rates),
            "moves": sweeper.moves,
        }


def run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="cobot bench sim", description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=20, help="frames per render size (median of these)")
    parser.add_argument("--physics-seconds", type=float, default=5, help="1-s windows per physics case")
    parser.add_argument("--stream-seconds", type=float, default=15, help="1-s windows of streaming")
    parser.add_argument("--fps", type=int, default=15, help="stream frame rate to ask for")
    parser.add_argument("--renderer", choices=("auto", "egl", "tiny"), default="auto")
    parser.add_argument("--only", choices=("render", "physics", "stream"), action="append",
                        help="run only these parts (repeatable)")
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args(argv)
    if args.frames < 1 or args.physics_seconds < 1 or args.stream_seconds < 1 or not 1 <= args.fps <= 60:
        parser.error("--frames, --physics-seconds and --stream-seconds must be >= 1, --fps in 1..60")
    parts = args.only or ["render", "physics", "stream"]

    results: dict = {"machine": machine_description(), "command": "cobot bench sim " + " ".join(argv)}
    if "render" in parts:
        results["render"] = bench_render(args.frames, args.renderer)
    if "physics" in parts:
        results["physics"] = bench_physics(args.physics_seconds)
    if "stream" in parts:
        results["stream_640x480"] = bench_stream(args.stream_seconds, args.fps, 640, 480, args.renderer)
    report(results)
    write_json(args.json, results)
    return 0


def report(results: dict) -> None:
    out = sys.stdout
    print(f"machine: {results['machine']}", file=out)
    if "render" in results:
        r = results["render"]
        print(f"wrist camera render ({r['renderer']}):", file=out)
        for size in ("640x480", "320x240"):
            print(f"  {size}: median {r[size]['median_ms']:.1f} ms, p90 {r[size]['p90_ms']:.1f} ms "
                  f"({r[size]['frames']} frames)", file=out)
    if "physics" in results:
        r = results["physics"]
        print(f"physics (benchmark mode): {r['holding_steps_per_s']:.0f} steps/s holding, "
              f"{r['moving_steps_per_s']:.0f} steps/s moving "
              f"({r['real_time_factor_moving']:.1f}x real time)", file=out)
    if "stream_640x480" in results:
        r = results["stream_640x480"]
        print(f"stream 640x480 at {r['target_fps']} fps while moving in real time: "
              f"{r['fps_median']:.1f} fps median (min {r['fps_min']:.1f}), real-time factor "
              f"{r['real_time_factor_median']:.3f} median (min {r['real_time_factor_min']:.3f})",
              file=out)
