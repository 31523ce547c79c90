"""Fixtures for the browser tests: a real ``cobot serve`` and Debian's Chromium driven by
Playwright (which never downloads a browser of its own here). Every test here that uses the
browser skips where ``/usr/bin/chromium`` is absent (CI installs it: ``.ci/run``)."""

from __future__ import annotations

import math
import os
import re
import time
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import expect

from server.bench.ui import CHROMIUM, launch_chromium

os.environ.setdefault("PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD", "1")


def pytest_collection_modifyitems(config, items):
    """Tests that use the browser skip where Chromium is missing."""
    if Path(CHROMIUM).exists():
        return
    skip = pytest.mark.skip(reason=f"browser tests need Debian's Chromium at {CHROMIUM} "
                                   "(apt-get install chromium)")
    here = Path(__file__).parent
    for item in items:
        if here in Path(item.fspath).parents and "browser" in getattr(item, "fixturenames", ()):
            item.add_marker(skip)


@pytest.fixture(scope="session")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        browser = launch_chromium(playwright)
        yield browser
        browser.close()


@pytest.fixture(scope="module")
def server(tmp_path_factory, request):
    """One ``cobot serve`` for the module (simulation as fast as it goes, no auto-training), with
    its 3D view on a free port if the module sets ``WITH_3D_VIEW = True``."""
    from server.process import ServerProcess, free_port

    env = {"COBOT_AUTO_TRAIN": "false", "COBOT_REALTIME": "false"}
    if getattr(request.module, "WITH_3D_VIEW", False):
        env |= {"COBOT_VISER_ENABLED": "true", "COBOT_VISER_PORT": str(free_port())}
    process = ServerProcess(tmp_path_factory.mktemp("ui-server") / "data", env)
    process.start()
    yield process
    process.stop()


@pytest.fixture
def api(server):
    with httpx.Client(base_url=server.url, timeout=60.0) as client:
        yield client


@pytest.fixture(scope="session")
def screenshots(tmp_path_factory) -> Path:
    """Where the tests save screenshots of the page's main states (``COBOT_UI_SCREENSHOTS``
    to choose the folder)."""
    chosen = os.environ.get("COBOT_UI_SCREENSHOTS")
    folder = Path(chosen) if chosen else tmp_path_factory.mktemp("ui-screenshots")
    folder.mkdir(parents=True, exist_ok=True)
    return folder


class Console:
    """The page's console errors and uncaught exceptions. Chromium also logs each HTTP answer
    of 4xx as an error ("Failed to load resource"): those the tests provoke on purpose (a
    refused action, a missing model, a 401) are the API's answers, not the page's errors."""

    EXPECTED = re.compile(r"^Failed to load resource: the server responded with a status of 4\d\d")

    def __init__(self, page) -> None:
        self.errors: list[str] = []
        page.on("console", self._console)
        page.on("pageerror", lambda e: self.errors.append(f"exception: {e}"))

    def _console(self, message) -> None:
        if message.type == "error" and not self.EXPECTED.match(message.text):
            self.errors.append(f"console: {message.text} ({message.location.get('url', '')})")


def wait_until(predicate, timeout=20.0, what="condition"):
    """Polls ``predicate`` until it returns something true, which is returned."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


class Lab:
    """The server's robot, scene and demonstrations through the API, for setting up a test and
    checking what the page did."""

    wait_until = staticmethod(wait_until)

    def __init__(self, api: httpx.Client) -> None:
        self.api = api

    def ok(self, response: httpx.Response, status: int = 200):
        assert response.status_code == status, response.text
        return response.json() if response.content else None

    def state(self) -> dict:
        return self.ok(self.api.get("/api/robot/state"))

    def ee_position(self) -> list[float]:
        return self.state()["ee_pose"]["position"]

    def wait_still(self, timeout: float = 30.0) -> None:
        self.wait_until(lambda: not self.state()["moving"], timeout, "the robot to stand still")

    def end_replays(self) -> None:
        """Stop every replay still running or paused (one an earlier test left, say)."""
        for run in self.ok(self.api.get("/api/replays?limit=200"))["items"]:
            if run["status"] in ("running", "paused"):
                self.api.post(f"/api/replays/{run['id']}/stop")
        self.api.post("/api/robot/stop")

    def reset(self) -> None:
        """E-stop released, gripper open, robot at home, the default scene."""
        self.api.post("/api/robot/estop/clear")
        self.api.post("/api/robot/gripper", json={"action": "open"})
        self.ok(self.api.post("/api/robot/home"))
        self.ok(self.api.post("/api/scene/reset", json={"preset": "default"}))

    def move_to(self, position, orientation) -> None:
        self.ok(self.api.post("/api/robot/move/pose", json={"position": list(position),
                                                            "orientation": list(orientation)}))

    def scene_object(self, name: str) -> dict:
        return next(o for o in self.ok(self.api.get("/api/scene/objects")) if o["name"] == name)

    def lego_grasp(self):
        """The oracle grasp of the lego brick (as ``SceneObject.top_down_grasp``), from the API."""
        from sim_backend.scene import TABLE_TOP
        from sim_backend.sim_panda import top_down_orientation

        lego = self.scene_object("lego")
        cx, cy, _ = lego["center"]
        height = lego["aabb_max"][2] - lego["aabb_min"][2]
        z = max(lego["aabb_max"][2] - min(0.025, 0.5 * height), TABLE_TOP + 0.014)
        yaw = lego["yaw"] + (math.pi / 2 if lego["size"][0] < lego["size"][1] else 0.0)
        return (cx, cy, z), top_down_orientation((yaw + math.pi / 2) % math.pi - math.pi / 2)

    def lego_in_bin(self) -> bool:
        from sim_backend.scene import BIN_POSITION

        x, y, z = self.scene_object("lego")["center"]
        return abs(x - BIN_POSITION[0]) < 0.13 and abs(y - BIN_POSITION[1]) < 0.13 and z < 0.08

    def pick_and_place_plan(self):
        """(position, orientation, action) of a lego-to-bin demonstration: hover, pick, over
        the bin, place."""
        from sim_backend.scene import BIN_POSITION
        from sim_backend.sim_panda import top_down_orientation

        grasp, down = self.lego_grasp()
        bx, by, _ = BIN_POSITION
        return [((grasp[0], grasp[1], grasp[2] + 0.25), down, "move"), (grasp, down, "pick"),
                ((bx, by, 0.25), top_down_orientation(0.0), "move"),
                ((bx, by, 0.15), top_down_orientation(0.0), "place")]

    def record_pick_and_place(self, name: str) -> dict:
        """A lego-to-bin demonstration recorded through the API; the scene and robot reset
        afterwards. Returns the demonstration."""
        self.reset()
        demo = self.ok(self.api.post("/api/demonstrations", json={"name": name}), 201)
        for position, orientation, action in self.pick_and_place_plan():
            self.move_to(position, orientation)
            self.ok(self.api.post(f"/api/demonstrations/{demo['id']}/steps", json={"action": action}), 201)
        self.reset()
        return self.ok(self.api.get(f"/api/demonstrations/{demo['id']}"))

    def replays(self, demo_id: int) -> list[dict]:
        return self.ok(self.api.get(f"/api/replays?demonstration_id={demo_id}"))["items"]

    @staticmethod
    def create_with_keyboard(page, name: str) -> None:
        page.keyboard.press("n")
        expect(page.locator("#new-demo-name")).to_be_focused()
        page.keyboard.type(name)  # letters that are shortcuts too: ignored while typing
        page.keyboard.press("Enter")
        expect(page.locator("#open-demo-name")).to_contain_text(name)
        expect(page.locator("#new-demo-name")).not_to_be_focused()

    def open_demo(self, page, name: str) -> None:
        """Reload the page and open the demonstration ``name`` by clicking it."""
        page.reload(wait_until="domcontentloaded")
        page.wait_for_selector("body[data-ready=true]")
        page.locator("#demos button.link", has_text=name).first.click()
        expect(page.locator("#open-demo-name")).to_contain_text(name)


@pytest.fixture
def lab(api) -> Lab:
    return Lab(api)


@pytest.fixture(scope="module")
def pick_and_place(server) -> dict:
    """A lego-to-bin demonstration "pick and place" (hover, pick, over the bin, place), recorded
    through the API once per module."""
    with httpx.Client(base_url=server.url, timeout=60.0) as client:
        return Lab(client).record_pick_and_place("pick and place")


@pytest.fixture
def page(browser, server, api):
    """The operator's page, loaded and ready; ``page.console.errors`` lists its errors."""
    api.post("/api/robot/estop/clear")
    context = browser.new_context(viewport={"width": 1400, "height": 900})
    page = context.new_page()
    page.console = Console(page)
    page.set_default_timeout(20_000)
    page.goto(server.url + "/", wait_until="domcontentloaded")  # the MJPEG image never ends loading
    page.wait_for_selector("body[data-ready=true]")
    yield page
    errors = list(page.console.errors)
    context.close()
    assert errors == [], "the page logged errors"
