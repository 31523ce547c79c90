"""The page's live state in a real browser: marked not live while the server is away, live again
by itself once it is back (in a module of its own: no other server runs meanwhile)."""

from __future__ import annotations

import re

from playwright.sync_api import expect


def test_live_state_goes_stale_when_the_server_goes_away_and_comes_back(browser, live_server_factory):
    from server.process import ServerProcess

    first = live_server_factory()
    again = ServerProcess(first.env["COBOT_DATA_DIR"], {"COBOT_AUTO_TRAIN": "false"})
    again.port, again.url, again.env["COBOT_PORT"] = first.port, first.url, str(first.port)  # a restart
    page = browser.new_page()
    try:
        page.goto(first.url + "/", wait_until="domcontentloaded")
        live, state = page.locator("#live"), page.locator("#robot-state")
        expect(live).to_have_text("live")
        expect(state).not_to_have_class(re.compile("stale"))
        first.kill()
        expect(live).to_contain_text("not live", timeout=10_000)
        expect(state).to_have_class(re.compile("stale"))
        again.start()
        expect(live).to_have_text("live", timeout=30_000)
        expect(state).not_to_have_class(re.compile("stale"))
    finally:
        page.close()
        again.stop()
