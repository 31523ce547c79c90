"""``cobot bench ui``: the operator's page in a real browser (issue 7's "Measure").

Usage::

    cobot bench ui                          # 10 recordings, then 10 s of the camera
    cobot bench ui --presses 5 --seconds 5 --json ui.json

Starts ``cobot serve`` (SQLite, simulated Panda in real time, no auto-training) on a free
loopback port, opens its page in Debian's Chromium (``/usr/bin/chromium``, driven by Playwright,
from the ``test`` extras) and measures:

* record-to-thumbnail: from the ``M`` key going down (the page's own keydown, on its clock) to
  the new step's thumbnail decoded on screen, for ``--presses`` recordings of a move step (after
  one warm-up); the robot is jogged between them so that every frame is new. Median, p90, max.
* the live camera's frame rate as the page displays it (its fps badge: frames shown over the last
  2 s), read every 0.5 s for ``--seconds``; the camera is configured for ``COBOT_CAMERA_FPS``.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import httpx
import numpy as np

from server.bench.common import machine_description, start_server, write_json
from server.core.config import Settings

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"]

MARK_KEYDOWN = """() => window.addEventListener("keydown", (event) => {
  if (event.key === "m") window.__pressedAt = performance.now();
}, true)"""
# Milliseconds since the key press once `n` thumbnails are all decoded; false until then.
THUMBNAILS_SHOWN = """(n) => {
  const images = [...document.querySelectorAll("#steps li.step img.thumb")];
  return images.length === n && images.every((i) => i.complete && i.naturalWidth > 0)
    && performance.now() - window.__pressedAt;
}"""


def launch_chromium(playwright, executable: str = CHROMIUM):
    """Debian's Chromium, headless (Playwright downloads no browser of its own here)."""
    return playwright.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS, headless=True)


def open_page(browser, url: str):
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    page.set_default_timeout(60_000)
    page.goto(url + "/", wait_until="domcontentloaded")  # the camera stream never ends loading
    page.wait_for_selector("body[data-ready=true]")
    page.wait_for_function("() => document.querySelector('#live').textContent === 'live'")
    page.wait_for_function("() => Number(document.querySelector('#camera-fps').dataset.fps) > 0")
    return page


def record_to_thumbnail(page, client: httpx.Client, presses: int) -> list[float]:
    """Seconds from the M key to the new thumbnail on screen, for each of ``presses`` + 1
    recordings (the first is a warm-up, left out)."""
    page.fill("#new-demo-name", "bench ui")
    page.press("#new-demo-name", "Enter")
    page.wait_for_function("() => document.querySelector('#open-demo-name').textContent.includes('bench ui')")
    page.evaluate(MARK_KEYDOWN)
    times = []
    for i in range(presses + 1):
        client.post("/api/robot/jog", json={"dz": 0.01 if i % 2 else -0.01}).raise_for_status()
        page.keyboard.press("m")
        shown = page.wait_for_function(THUMBNAILS_SHOWN, arg=i + 1, polling="raf")
        times.append(shown.json_value() / 1000)
    return times[1:]


def displayed_fps(page, seconds: float) -> list[float]:
    samples = []
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        time.sleep(0.5)
        samples.append(float(page.get_attribute("#camera-fps", "data-fps")))
    return samples


def run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="cobot bench ui", description=__doc__.split("\n\n")[0])
    parser.add_argument("--presses", type=int, default=10, help="recordings timed (median of these)")
    parser.add_argument("--seconds", type=float, default=10.0, help="how long the fps badge is read")
    parser.add_argument("--chromium", default=CHROMIUM, help=f"the browser (default {CHROMIUM})")
    parser.add_argument("--json", help="also write the results to this file")
    args = parser.parse_args(argv)
    if args.presses < 1 or args.seconds <= 0:
        parser.error("--presses must be >= 1 and --seconds > 0")
    if not Path(args.chromium).exists():
        raise SystemExit(f"cobot bench ui: no browser at {args.chromium} (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise SystemExit("cobot bench ui: needs Playwright (pip install -e '.[test]')") from None

    results: dict = {"machine": machine_description(), "command": "cobot bench ui " + " ".join(argv),
                     "camera_fps_setting": Settings().camera_fps}  # the server inherits this environment
    with tempfile.TemporaryDirectory(prefix="cobot-bench-ui-") as data_dir:
        server = start_server(data_dir, {"COBOT_DATABASE_URL": "", "COBOT_AUTO_TRAIN": "0"}, "cobot bench ui")
        try:
            with sync_playwright() as playwright, httpx.Client(base_url=server.url, timeout=60) as client:
                browser = launch_chromium(playwright, args.chromium)
                try:
                    page = open_page(browser, server.url)
                    fps = displayed_fps(page, args.seconds)
                    times = record_to_thumbnail(page, client, args.presses)
                finally:
                    browser.close()
        finally:
            server.stop()

    ms = np.asarray(times) * 1000
    results["record_to_thumbnail"] = {"n": len(times), "median_ms": float(np.median(ms)),
                                      "p90_ms": float(np.percentile(ms, 90)), "max_ms": float(ms.max()),
                                      "all_ms": [round(float(m), 1) for m in ms]}
    results["displayed_fps"] = {"n": len(fps), "median": statistics.median(fps), "min": min(fps),
                                "max": max(fps)}
    r, f = results["record_to_thumbnail"], results["displayed_fps"]
    print(f"machine: {results['machine']}; camera set to {results['camera_fps_setting']} fps")
    print(f"record key to thumbnail on screen: median {r['median_ms']:.0f} ms, p90 {r['p90_ms']:.0f} ms, "
          f"max {r['max_ms']:.0f} ms ({r['n']} recordings)")
    print(f"camera frame rate the page displays: median {f['median']:.1f} fps "
          f"(min {f['min']:.1f}, max {f['max']:.1f}; {f['n']} readings over {args.seconds:g} s)")
    write_json(args.json, results)
    return 0
