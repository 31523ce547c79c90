"""Fixtures for the browser tests: a real ``cobot serve`` and Debian's Chromium driven by
Playwright (which never downloads a browser of its own here). Every test here that uses the
browser skips where ``/usr/bin/chromium`` is absent (CI installs it: ``.ci/run``)."""

from __future__ import annotations

import os
from pathlib import Path

import httpx
import pytest

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"]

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
        browser = playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS,
                                             headless=True)
        yield browser
        browser.close()


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """One ``cobot serve`` for the module (simulation as fast as it goes, no auto-training)."""
    from server.process import ServerProcess

    process = ServerProcess(tmp_path_factory.mktemp("ui-server") / "data",
                            {"COBOT_AUTO_TRAIN": "false", "COBOT_REALTIME": "false"})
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
    """The page's console errors and uncaught exceptions."""

    def __init__(self, page) -> None:
        self.errors: list[str] = []
        page.on("console", lambda m: self.errors.append(f"console: {m.text}") if m.type == "error" else None)
        page.on("pageerror", lambda e: self.errors.append(f"exception: {e}"))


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
    context.close()
