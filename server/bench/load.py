"""``cobot bench load``: many camera viewers and a steady API load against one ``cobot serve``.

Usage::

    cobot bench load                                   # 20 viewers + 50 requests/s for 60 s
    cobot bench load --viewers 5 --rate 20 --seconds 15 --json load.json

Starts ``cobot serve`` (SQLite, simulated Panda in real time, the embedded worker) on a free
loopback port, records a small demonstration (two steps with frames), then for ``--seconds``:

* ``--viewers`` clients each hold the MJPEG stream ``GET /api/camera/stream`` open and count the
  frames they receive;
* requests go out at a fixed ``--rate`` per second (open loop: one is sent every 1/rate s
  whether or not the previous ones have answered, so a slow server shows up as latency, not as
  a lower rate), cycling through the robot state, the demonstrations list, the demonstration,
  a step thumbnail and the scene's objects;
* the server's resident memory is sampled every second.

Reports errors (any non-2xx answer, dropped stream or exception), the API's latency median and
p99, each viewer's frame rate, and the server's memory at the start, the end and its peak (and
the growth over the second half of the run, which stays near zero when memory is flat).
"""

from __future__ import annotations

import argparse
import asyncio
import statistics
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

from server.bench.common import machine_description, start_server, write_json

BOUNDARY = b"--frame\r\n"


def rss_mib(pid: int) -> float:
    """Resident memory of process ``pid`` in MiB (Linux)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for process {pid}")


async def viewer(client: httpx.AsyncClient, until: float, errors: list[str]) -> float:
    """Frames per second one viewer receives until ``until`` (monotonic clock)."""
    count, first_at, tail = 0, None, b""
    try:
        async with client.stream("GET", "/api/camera/stream") as response:
            response.raise_for_status()
            async for chunk in response.aiter_bytes():
                data = tail + chunk
                found = data.count(BOUNDARY)
                tail = data[-(len(BOUNDARY) - 1):]
                if found:
                    if first_at is None:
                        first_at, found = time.monotonic(), found - 1
                    count += found
                if time.monotonic() >= until:
                    break
    except httpx.HTTPError as exc:
        errors.append(f"stream: {exc!r}")
    if first_at is None:
        errors.append("stream: no frame received")
        return 0.0
    return count / max(time.monotonic() - first_at, 1e-9)


async def api_load(client: httpx.AsyncClient, paths: list[str], rate: float, until: float,
                   latencies: list[float], errors: list[str]) -> int:
    """Send one request every 1/rate s until ``until``, cycling through ``paths``; the count sent."""

    async def one(path: str) -> None:
        started = time.perf_counter()
        try:
            response = await client.get(path)
            if response.status_code >= 300:
                errors.append(f"GET {path}: {response.status_code}")
        except httpx.HTTPError as exc:
            errors.append(f"GET {path}: {exc!r}")
            return
        latencies.append(time.perf_counter() - started)

    tasks, sent = [], 0
    start = time.monotonic()
    while (due := start + sent / rate) < until:
        await asyncio.sleep(max(0.0, due - time.monotonic()))
        tasks.append(asyncio.create_task(one(paths[sent % len(paths)])))
        sent += 1
    await asyncio.gather(*tasks)
    return sent


async def memory_sampler(pid: int, until: float, samples: list[tuple[float, float]]) -> None:
    start = time.monotonic()
    while (now := time.monotonic()) < until:
        samples.append((now - start, rss_mib(pid)))
        await asyncio.sleep(1.0)


def seed(base_url: str) -> list[str]:
    """A demonstration with two recorded steps; the GET paths the load cycles through."""
    with httpx.Client(base_url=base_url, timeout=60) as client:
        demo = client.post("/api/demonstrations", json={"name": "load"}).raise_for_status().json()
        for action in ("move", "move"):
            client.post(f"/api/demonstrations/{demo['id']}/steps", json={"action": action}).raise_for_status()
        steps = client.get(f"/api/demonstrations/{demo['id']}").raise_for_status().json()["steps"]
    return ["/api/robot/state", "/api/demonstrations", f"/api/demonstrations/{demo['id']}",
            steps[0]["thumbnail_url"], "/api/scene/objects"]


async def measure(base_url: str, pid: int, viewers: int, rate: float, seconds: float) -> dict:
    paths = seed(base_url)
    errors: list[str] = []
    latencies: list[float] = []
    memory: list[tuple[float, float]] = []
    limits = httpx.Limits(max_connections=viewers + 200, max_keepalive_connections=50)
    async with httpx.AsyncClient(base_url=base_url, timeout=30, limits=limits) as client:
        until = time.monotonic() + seconds
        results = await asyncio.gather(
            api_load(client, paths, rate, until, latencies, errors),
            memory_sampler(pid, until, memory),
            *(viewer(client, until, errors) for _ in range(viewers)))
    sent, fps = results[0], [f for f in results[2:]]
    half = [m for t, m in memory if t >= seconds / 2]
    return {
        "requests_sent": sent, "requests_answered": len(latencies), "errors": len(errors),
        "error_samples": errors[:10],
        "api_latency_ms": {"median": 1000 * statistics.median(latencies),
                           "p99": 1000 * float(np.percentile(latencies, 99)),
                           "max": 1000 * max(latencies)} if latencies else None,
        "viewer_fps": {"median": statistics.median(fps), "min": min(fps)} if fps else None,
        "server_rss_mib": {"start": memory[0][1], "end": memory[-1][1], "peak": max(m for _, m in memory),
                           "second_half_growth": half[-1] - half[0] if len(half) > 1 else 0.0},
    }


def run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="cobot bench load", description=__doc__.split("\n\n")[0])
    parser.add_argument("--viewers", type=int, default=20, help="MJPEG stream clients")
    parser.add_argument("--rate", type=float, default=50.0, help="API requests per second")
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args(argv)
    if args.viewers < 0 or args.rate <= 0 or args.seconds <= 0:
        parser.error("need --viewers >= 0, --rate > 0 and --seconds > 0")
    with tempfile.TemporaryDirectory(prefix="cobot-bench-load-") as data_dir:
        server = start_server(data_dir, {}, "cobot bench load")
        try:
            results = asyncio.run(measure(server.url, server.process.pid, args.viewers, args.rate,
                                          args.seconds))
        finally:
            server.stop()
    results = {"machine": machine_description(), "command": "cobot bench load " + " ".join(argv),
               "viewers": args.viewers, "rate": args.rate, "seconds": args.seconds, **results}
    latency, fps, rss = results["api_latency_ms"], results["viewer_fps"], results["server_rss_mib"]
    print(f"machine: {results['machine']}")
    print(f"{args.viewers} viewers + {args.rate:g} requests/s for {args.seconds:g} s: "
          f"{results['requests_answered']}/{results['requests_sent']} answered, {results['errors']} errors")
    if latency:
        print(f"API latency: median {latency['median']:.1f} ms, p99 {latency['p99']:.1f} ms, max "
              f"{latency['max']:.1f} ms")
    if fps:
        print(f"camera per viewer: median {fps['median']:.1f} fps, min {fps['min']:.1f} fps")
    print(f"server memory: {rss['start']:.0f} MiB at the start, {rss['end']:.0f} at the end, peak "
          f"{rss['peak']:.0f}, {rss['second_half_growth']:+.1f} over the second half")
    for sample in results["error_samples"]:
        print(f"  error: {sample}")
    write_json(args.json, results)
    return 0 if results["errors"] == 0 else 1
