"""``cobot bench train``: wall time of the default GraspNet training on this machine.

Usage::

    cobot bench train                          # 3 runs of 1000 iterations x 128, a few minutes
    cobot bench train --runs 1 --iterations 200 --json train.json
    cobot bench train --frame hover.png        # a real hover frame instead of the synthetic one

Measures, per run of :func:`workers.training.train` with the default config (seed 001, section
5.3: 1000 iterations, batch 128, Adam, lr 0.001, MSE) on ``--threads`` torch threads: the wall
time including sample generation and the held-out evaluation, the share of it spent generating
samples, samples per second, and the held-out metrics (Q accuracy, angle error). Reports the
median of ``--runs`` (target: <= 60 s on the 2-core development machine). With the synthetic frame
it also checks what the controller needs: the heat-map maximum on frames where the object was
moved and turned (error in map cells) and the angle read there.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time

import cv2
import numpy as np
import torch
from tqdm import tqdm

from server.bench.common import machine_description, write_json
from workers import synthetic
from workers.dataset import angle_label
from workers.graspnet import best_grasp, heat_map, model_from_bytes, pixel_to_cell, prepare_for_inference
from workers.training import TrainingConfig, train


def load_average() -> list[float]:
    try:
        return [round(v, 2) for v in os.getloadavg()]
    except OSError:
        return []


def placement_check(state_dict: bytes, placements: int = 20, seed: int = 1) -> dict:
    """Heat-map maximum vs. the object's true cell on synthetic frames with the object moved
    anywhere in view, clear of the distractors, and turned by up to +-160 deg."""
    model = prepare_for_inference(model_from_bytes(state_dict))
    rng = np.random.default_rng(seed)
    cell_errors, angle_errors = [], []
    while len(cell_errors) < placements:
        x, y = rng.uniform(90, 550), rng.uniform(90, 390)
        angle = rng.uniform(-math.radians(160), math.radians(160))
        if not synthetic.clear_spot(x, y):
            continue
        frame, _ = synthetic.hover_frame(x, y, angle)
        best = best_grasp(*heat_map(model, frame))
        row, col = pixel_to_cell(x, y)
        cell_errors.append(max(abs(best.row - row), abs(best.col - col)))
        angle_errors.append(abs(best.angle - float(angle_label(torch.tensor(angle)))))
    return {
        "placements": placements,
        "max_cell_error": max(cell_errors),
        "within_two_cells": sum(e <= 2 for e in cell_errors) / placements,
        "median_angle_error_rad": statistics.median(angle_errors),
    }


def usable_after(checkpoints: list[tuple[int, float, bytes]]) -> dict | None:
    """The first checkpoint (iteration, seconds into the run) from which on every later one puts
    the heat-map maximum within two cells of the moved object on all placements: how soon the
    operator can try the smart controller while the model still trains (seed 001, section 3.5)."""
    first = None
    for iteration, elapsed, weights in checkpoints:
        if placement_check(weights)["within_two_cells"] == 1.0:
            first = first or {"iteration": iteration, "elapsed_s": elapsed}
        else:
            first = None
    return first


def run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="cobot bench train", description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=3, help="training runs (median of these)")
    parser.add_argument("--iterations", type=int, default=1000)
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--threads", type=int, default=2, help="torch threads")
    parser.add_argument("--frame", help="PNG hover frame (default: the synthetic table and object)")
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args(argv)
    if args.runs < 1:
        parser.error("--runs must be >= 1")
    try:
        config = TrainingConfig(iterations=args.iterations, batch_size=args.batch_size, threads=args.threads)
    except ValueError as exc:
        parser.error(str(exc))
    if args.frame:
        image = cv2.imread(args.frame, cv2.IMREAD_COLOR)
        if image is None:
            parser.error(f"cannot read {args.frame}")
        frame = np.ascontiguousarray(image[:, :, ::-1])
    else:
        frame, _ = synthetic.hover_frame()

    results: dict = {"machine": machine_description(), "command": "cobot bench train " + " ".join(argv),
                     "config": config.model_dump(mode="json"), "load_average_before": load_average(),
                     "runs": []}
    for i in range(args.runs):
        checkpoints: list[tuple[int, float, bytes]] = []
        started = time.perf_counter()
        with tqdm(total=config.iterations, desc=f"training run {i + 1}/{args.runs}", unit="it",
                  leave=False) as bar:
            result = train([frame], config.model_copy(update={"seed": i}),
                           on_progress=lambda it, loss: (bar.update(1), bar.set_postfix(loss=f"{loss:.4f}")),
                           # train() calls these before this iteration ends
                           on_checkpoint=lambda c: checkpoints.append(  # noqa: B023 - see above
                               (c.iteration, time.perf_counter() - started, c.state_dict)))  # noqa: B023
        entry = {"timings": result.timings, "metrics": result.metrics, "final_loss": result.loss_curve[-1]}
        if not args.frame:
            entry["placement_check"] = placement_check(result.state_dict)
            entry["usable_after"] = usable_after(checkpoints)
        results["runs"].append(entry)
    results["load_average_after"] = load_average()
    runs = results["runs"]
    median = lambda key, part="timings": statistics.median(r[part][key] for r in runs)  # noqa: E731
    results["median"] = {
        "total_s": median("total_s"),
        "data_s": median("data_s"),
        "data_share": median("data_share"),
        "samples_per_s": median("samples_per_s"),
        "q_accuracy": median("q_accuracy", "metrics"),
        "angle_error_rad": median("angle_error_rad", "metrics"),
        "angle_error_in_range_rad": median("angle_error_in_range_rad", "metrics"),
    }
    usable = [r["usable_after"]["elapsed_s"] for r in runs if r.get("usable_after")]
    if len(usable) == len(runs):
        results["median"]["usable_after_s"] = statistics.median(usable)
    report(results)
    write_json(args.json, results)
    return 0


def report(results: dict) -> None:
    out = sys.stdout
    config = results["config"]
    print(f"machine: {results['machine']}", file=out)
    print(f"load average before / after: {results['load_average_before']} / {results['load_average_after']}",
          file=out)
    print(f"training: {config['iterations']} iterations x batch {config['batch_size']}, "
          f"{config['threads']} threads", file=out)
    for i, r in enumerate(results["runs"], 1):
        t, m = r["timings"], r["metrics"]
        line = (f"  run {i}: {t['total_s']:.1f} s ({100 * t['data_share']:.0f}% generating samples), "
                f"{t['samples_per_s']:.0f} samples/s; Q accuracy {100 * m['q_accuracy']:.1f}%, "
                f"angle error {m['angle_error_rad']:.3f} rad "
                f"({m['angle_error_in_range_rad']:.3f} within +-45 deg)")
        if "placement_check" in r:
            p = r["placement_check"]
            line += (f"; moved object: max {p['max_cell_error']:.2f} cells off, "
                     f"{100 * p['within_two_cells']:.0f}% within 2 cells, "
                     f"median angle error {p['median_angle_error_rad']:.3f} rad")
        if r.get("usable_after"):
            u = r["usable_after"]
            line += f"; usable from iteration {u['iteration']} ({u['elapsed_s']:.1f} s)"
        print(line, file=out)
    m = results["median"]
    print(f"median: {m['total_s']:.1f} s per training (target <= 60 s), {100 * m['data_share']:.0f}% "
          f"generating samples, {m['samples_per_s']:.0f} samples/s; Q accuracy {100 * m['q_accuracy']:.1f}%, "
          f"angle error {m['angle_error_rad']:.3f} rad ({m['angle_error_in_range_rad']:.3f} within +-45 deg; "
          f"paper: 0.09)", file=out)
    if "usable_after_s" in m:
        print(f"a model that finds the moved object on every placement after {m['usable_after_s']:.1f} s "
              f"(median)", file=out)
