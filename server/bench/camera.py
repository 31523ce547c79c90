"""``cobot bench camera``: the wrist-camera stream and the API while a model trains.

Usage::

    cobot bench camera                     # 3 x 10 s idle, then 3 x 10 s during a default training
    cobot bench camera --seconds 5 --windows 2 --json camera.json

Starts ``cobot serve`` (SQLite, simulated Panda in real time, the embedded training worker) on a
free loopback port, records a move step and a pick step, and measures over HTTP, first with
nothing else going on and then while the pick step's GraspNet trains with the default config
(issue 5: training runs in a process of its own so that the robot, the camera stream and the UI
stay responsive):

* the MJPEG stream's frame rate (``GET /api/camera/stream``, frames received per second over
  each window; the camera is configured for ``COBOT_CAMERA_FPS``, 15 by default);
* the latency of ``GET /api/robot/state``, polled every 50 ms alongside.

Every training window must end with the run still running, so that each one measures the stream
during training, not after it; the run is cancelled at the end.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import threading
import time

import httpx
import numpy as np

from server.bench.common import machine_description, start_server, write_json
from server.core.config import Settings

BOUNDARY = b"--frame\r\n"


def stream_fps(base_url: str, seconds: float) -> float:
    """Frames per second received from the MJPEG stream over ``seconds`` (after its first frame,
    which may wait for the renderer)."""
    count, first_at = 0, None
    tail = b""
    with httpx.Client(base_url=base_url, timeout=30) as client:
        with client.stream("GET", "/api/camera/stream") as response:
            response.raise_for_status()
            for chunk in response.iter_bytes():
                data = tail + chunk
                found = data.count(BOUNDARY)
                tail = data[-(len(BOUNDARY) - 1):]
                if found:
                    now = time.perf_counter()
                    if first_at is None:
                        first_at, found = now, found - 1
                    count += found
                if first_at is not None and time.perf_counter() - first_at >= seconds:
                    break
    elapsed = time.perf_counter() - first_at
    return count / elapsed


class StatePoller(threading.Thread):
    """``GET /api/robot/state`` every ``period`` s until stopped; keeps the latencies."""

    def __init__(self, base_url: str, period: float = 0.05) -> None:
        super().__init__(daemon=True)
        self.base_url, self.period = base_url, period
        self.latencies: list[float] = []
        self.done = threading.Event()

    def run(self) -> None:
        with httpx.Client(base_url=self.base_url, timeout=30) as client:
            while not self.done.is_set():
                start = time.perf_counter()
                client.get("/api/robot/state").raise_for_status()
                self.latencies.append(time.perf_counter() - start)
                self.done.wait(self.period)


def measure(base_url: str, seconds: float) -> dict:
    poller = StatePoller(base_url)
    poller.start()
    try:
        fps = stream_fps(base_url, seconds)
    finally:
        poller.done.set()
        poller.join()
    ms = np.asarray(poller.latencies) * 1000
    return {"fps": fps, "state_median_ms": float(np.median(ms)), "state_p99_ms": float(np.percentile(ms, 99)),
            "state_requests": len(ms)}


def wait_until_training(client: httpx.Client, run_id: int, timeout: float = 120.0) -> dict:
    """Wait until the run is past its first iteration (the child process has started, loaded its
    data and is training)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        run = client.get(f"/api/training-runs/{run_id}").json()
        if run["status"] == "running" and run["iteration"] > 0:
            return run
        if run["status"] not in ("queued", "running"):
            raise SystemExit(f"cobot bench camera: training run {run_id} ended ({run['status']}): "
                             f"{run.get('error')}")
        time.sleep(0.2)
    raise SystemExit(f"cobot bench camera: training run {run_id} did not start training in {timeout:.0f} s")


def run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="cobot bench camera", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="length of each measuring window")
    parser.add_argument("--windows", type=int, default=3, help="windows per phase (median of these)")
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args(argv)
    if args.seconds <= 0 or args.windows < 1:
        parser.error("--seconds must be > 0 and --windows >= 1")

    results: dict = {"machine": machine_description(), "command": "cobot bench camera " + " ".join(argv),
                     "camera_fps_setting": Settings().camera_fps}  # the server inherits this environment
    with tempfile.TemporaryDirectory(prefix="cobot-bench-camera-") as data_dir:
        server = start_server(data_dir, {"COBOT_DATABASE_URL": "", "COBOT_AUTO_TRAIN": "0"},
                              "cobot bench camera")
        try:
            with httpx.Client(base_url=server.url, timeout=60) as client:
                demo = client.post("/api/demonstrations", json={"name": "bench camera"}).json()
                steps = f"/api/demonstrations/{demo['id']}/steps"
                client.post(steps, json={"action": "move"}).raise_for_status()
                pick = client.post(steps, json={"action": "pick"})
                pick.raise_for_status()
                results["idle"] = [measure(server.url, args.seconds) for _ in range(args.windows)]

                queued = client.post(f"{steps}/{pick.json()['id']}/train")
                queued.raise_for_status()
                run_id = queued.json()["id"]
                wait_until_training(client, run_id)
                training = []
                for _ in range(args.windows):
                    training.append(measure(server.url, args.seconds))
                    status = client.get(f"/api/training-runs/{run_id}").json()
                    if status["status"] != "running":
                        raise SystemExit(f"cobot bench camera: the run ended ({status['status']}) during a "
                                         "window; use shorter or fewer windows")
                    training[-1]["iteration"] = status["iteration"]
                results["training"] = training
                client.post(f"/api/training-runs/{run_id}/cancel")
        finally:
            server.stop()

    print(f"machine: {results['machine']}; camera set to {results['camera_fps_setting']} fps")
    for phase in ("idle", "training"):
        windows = results[phase]
        results[f"{phase}_median"] = {key: statistics.median(w[key] for w in windows)
                                      for key in ("fps", "state_median_ms", "state_p99_ms")}
        m = results[f"{phase}_median"]
        print(f"{phase:9s}: camera stream {m['fps']:.1f} fps, GET /api/robot/state median "
              f"{m['state_median_ms']:.1f} ms, p99 {m['state_p99_ms']:.1f} ms "
              f"(median of {len(windows)} x {args.seconds:g} s windows)")
    write_json(args.json, results)
    return 0
