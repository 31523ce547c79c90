"""``cobot bench api``: latency of the dataset store's API on a real ``cobot serve``.

Usage::

    cobot bench api                       # starts its own `cobot serve` on a temporary data dir
    cobot bench api --recordings 50 --json api.json

Starts ``cobot serve`` (SQLite, simulated Panda in real time) in a subprocess on a free loopback
port and measures, over HTTP:

1. record: ``POST /api/demonstrations/{id}/steps`` (a move step: robot snapshot, fresh wrist
   frame, PNG encode, one transaction), the robot jogged a little between recordings so that
   every frame is new; two warm-up recordings first (the render process starts with the server).
   Target: median <= 150 ms.
2. list: ``GET /api/demonstrations`` (first page of 50, with step counts) with 1,000
   demonstrations stored. Target: p99 <= 50 ms.
3. thumbnail: ``GET /api/frames/{id}/thumbnail.jpg``. Target: p99 <= 20 ms.
"""

from __future__ import annotations

import argparse
import tempfile
import time

import httpx
import numpy as np
from tqdm import tqdm

from server.bench.common import machine_description, start_server, write_json


def summary(times: list[float]) -> dict:
    ms = np.asarray(times) * 1000
    return {"n": len(times), "median_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99)),
            "max_ms": float(ms.max())}


def timed(client: httpx.Client, method: str, url: str, **kwargs) -> tuple[float, httpx.Response]:
    start = time.perf_counter()
    response = client.request(method, url, **kwargs)
    elapsed = time.perf_counter() - start
    response.raise_for_status()
    return elapsed, response


def run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="cobot bench api", description=__doc__.split("\n\n")[0])
    parser.add_argument("--recordings", type=int, default=40)
    parser.add_argument("--demonstrations", type=int, default=1000)
    parser.add_argument("--requests", type=int, default=300, help="list and thumbnail requests each")
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args(argv)
    if min(args.recordings, args.demonstrations, args.requests) < 1:
        parser.error("counts must be >= 1")

    results: dict = {"machine": machine_description(), "command": "cobot bench api " + " ".join(argv)}
    with tempfile.TemporaryDirectory(prefix="cobot-bench-api-") as data_dir:
        server = start_server(data_dir, {"COBOT_DATABASE_URL": ""}, "cobot bench api")
        try:
            with httpx.Client(base_url=server.url, timeout=60) as client:
                demo = client.post("/api/demonstrations", json={"name": "bench"}).json()
                for _ in range(2):  # warm-up: the first frame waits for the render process to start
                    client.post(f"/api/demonstrations/{demo['id']}/steps", json={"action": "move"})
                record_times, frame_urls = [], []
                for i in tqdm(range(args.recordings), desc="record", unit="step", leave=False):
                    step = 0.01 if i % 2 else -0.01
                    client.post("/api/robot/jog", json={"dx": step, "dyaw": step}).raise_for_status()
                    elapsed, response = timed(client, "POST", f"/api/demonstrations/{demo['id']}/steps",
                                              json={"action": "move"})
                    record_times.append(elapsed)
                    frame_urls.append(response.json()["thumbnail_url"])
                results["record"] = summary(record_times)

                for i in tqdm(range(args.demonstrations - 1), desc="create demonstrations", leave=False):
                    client.post("/api/demonstrations", json={"name": f"demonstration {i}"}).raise_for_status()
                list_times = [timed(client, "GET", "/api/demonstrations", params={"limit": 50})[0]
                              for _ in tqdm(range(args.requests), desc="list", leave=False)]
                results["list"] = summary(list_times)
                results["list"]["stored"] = client.get("/api/demonstrations").json()["total"]

                thumb_times = [timed(client, "GET", frame_urls[i % len(frame_urls)])[0]
                               for i in tqdm(range(args.requests), desc="thumbnail", leave=False)]
                results["thumbnail"] = summary(thumb_times)
        finally:
            server.stop()

    print(f"machine: {results['machine']}")
    for name, target in (("record", "median <= 150 ms"), ("list", "p99 <= 50 ms"),
                         ("thumbnail", "p99 <= 20 ms")):
        r = results[name]
        print(f"{name}: median {r['median_ms']:.1f} ms, p99 {r['p99_ms']:.1f} ms over {r['n']} "
              f"requests (target {target})")
    write_json(args.json, results)
    return 0

