"""``cobot bench inference``: GraspNet on full 480x640 frames, as the smart grasp controller runs it.

Usage::

    cobot bench inference                      # 200 frames after 20 warm-up frames, 2 threads
    cobot bench inference --frames 500 --threads 1 --json inference.json

Measures the median (and 90th percentile) time per frame of

1. forward: the network's forward pass alone on a ready 1x3x480x640 tensor (3x23x33 out), and
2. heat map: what a controller calls per camera frame: RGB uint8 frame -> tensor -> forward ->
   Q and angle maps as numpy arrays -> best cell (:func:`workers.graspnet.heat_map` and
   :func:`workers.graspnet.best_grasp`),

once with the weights in channels-last layout (:func:`workers.graspnet.prepare_for_inference`,
what the workers' inference uses) and once in the default contiguous layout, for comparison.
Target: <= 5 ms per frame on 2 threads (paper: 18.38 ms on a Jetson TX2). The weights do not
change the time; a seeded untrained network is used.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np
import torch
from tqdm import tqdm

from server.bench.common import machine_description, write_json
from server.bench.train import load_average
from workers.graspnet import GraspNet, best_grasp, frame_to_tensor, heat_map, prepare_for_inference


def _time(fn, frames: int, warmup: int, label: str) -> dict:
    for _ in range(warmup):
        fn()
    times = []
    for _ in tqdm(range(frames), desc=label, unit="frame", leave=False):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return {"median_ms": 1000 * statistics.median(times), "p90_ms": 1000 * float(np.percentile(times, 90)),
            "frames": frames}


def bench_layout(channels_last: bool, frames: int, warmup: int, frame: np.ndarray) -> dict:
    torch.manual_seed(0)
    model = GraspNet().eval()
    if channels_last:
        model = prepare_for_inference(model)
    x = frame_to_tensor(frame)
    if channels_last:
        x = x.contiguous(memory_format=torch.channels_last)

    def forward() -> None:
        with torch.inference_mode():
            model(x)

    def controller_step() -> None:
        best_grasp(*heat_map(model, frame))

    name = "channels_last" if channels_last else "contiguous"
    return {"forward": _time(forward, frames, warmup, f"forward ({name})"),
            "heat_map": _time(controller_step, frames, warmup, f"heat map ({name})")}


def run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="cobot bench inference", description=__doc__.split("\n\n")[0])
    parser.add_argument("--frames", type=int, default=200, help="timed frames (median of these)")
    parser.add_argument("--warmup", type=int, default=20, help="untimed frames first")
    parser.add_argument("--threads", type=int, default=2, help="torch threads")
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args(argv)
    if args.frames < 1 or args.warmup < 0 or args.threads < 1:
        parser.error("--frames and --threads must be >= 1, --warmup >= 0")
    previous = torch.get_num_threads()
    torch.set_num_threads(args.threads)
    try:
        frame = np.random.default_rng(0).integers(0, 256, (480, 640, 3), dtype=np.uint8)
        results: dict = {"machine": machine_description(), "command": "cobot bench inference "
                         + " ".join(argv),
                         "threads": args.threads, "load_average_before": load_average()}
        results["channels_last"] = bench_layout(True, args.frames, args.warmup, frame)
        results["contiguous"] = bench_layout(False, args.frames, args.warmup, frame)
        results["load_average_after"] = load_average()
    finally:
        torch.set_num_threads(previous)
    report(results)
    write_json(args.json, results)
    return 0


def report(results: dict) -> None:
    out = sys.stdout
    print(f"machine: {results['machine']}", file=out)
    print(f"load average before / after: {results['load_average_before']} / {results['load_average_after']}",
          file=out)
    print(f"480x640 frame -> 3x23x33, {results['threads']} threads, median (p90) of "
          f"{results['channels_last']['forward']['frames']} frames:", file=out)
    for layout in ("channels_last", "contiguous"):
        r = results[layout]
        print(f"  {layout:13s}: forward {r['forward']['median_ms']:.2f} ms ({r['forward']['p90_ms']:.2f}), "
              f"heat map + best cell {r['heat_map']['median_ms']:.2f} ms ({r['heat_map']['p90_ms']:.2f})",
              file=out)
    print("target: <= 5 ms (paper: 18.38 ms on a Jetson TX2)", file=out)
