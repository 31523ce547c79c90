"""The page against a server with an API token (``COBOT_API_TOKEN``), in a real browser: the
first 401 asks for the token (one dialog for every request refused meanwhile, again if it is
wrong), kept in sessionStorage; fetch sends it as a Bearer header, the WebSocket and images as
``?access_token=``."""

from __future__ import annotations

import importlib.util
import time

import httpx
import pytest
from playwright.sync_api import expect

TOKEN = "ui-test-token-7"
COUNT_DIALOGS = """
window.__dialogs = 0;
const showModal = HTMLDialogElement.prototype.showModal;
HTMLDialogElement.prototype.showModal = function () { window.__dialogs += 1; return showModal.call(this); };
"""


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """A ``cobot serve`` that requires the token (this module's own)."""
    if importlib.util.find_spec("server.api.security") is None:
        pytest.skip("the API token middleware (server/api/security.py) is not there yet")
    from server.process import ServerProcess

    process = ServerProcess(tmp_path_factory.mktemp("ui-auth-server") / "data",
                            {"COBOT_AUTO_TRAIN": "false", "COBOT_REALTIME": "false",
                             "COBOT_API_TOKEN": TOKEN})
    process.start()
    try:
        if httpx.get(f"{process.url}/api/robot/state").status_code != 401:
            pytest.skip("this server does not enforce COBOT_API_TOKEN yet")
        yield process
    finally:
        process.stop()


@pytest.fixture
def api(server):
    with httpx.Client(base_url=server.url, timeout=60.0,
                      headers={"Authorization": f"Bearer {TOKEN}"}) as client:
        yield client


def give_token(page, token: str) -> None:
    expect(page.locator("#token-dialog")).to_be_visible()
    page.locator("#token-input").fill(token)
    page.keyboard.press("Enter")


def test_the_page_asks_for_the_token_once_keeps_it_and_sends_it(page, lab, screenshots):
    page.add_init_script(COUNT_DIALOGS)
    page.reload(wait_until="domcontentloaded")
    dialog = page.locator("#token-dialog")
    expect(dialog).to_be_visible()
    expect(page.locator("#token-reason")).to_contain_text("requires its API token")
    page.screenshot(path=screenshots / "50-token-dialog.png")

    give_token(page, "not-the-token")
    expect(page.locator("#token-reason")).to_contain_text("the API token is wrong")  # asked again
    give_token(page, TOKEN)
    expect(dialog).to_be_hidden()
    # the dialog's "close" event, which keeps the token, comes a moment after it is hidden
    lab.wait_until(lambda: page.evaluate("() => sessionStorage.getItem('cobot.apiToken')") == TOKEN,
                   what="the token kept in sessionStorage")

    expect(page.locator("#live")).to_have_text("live")  # the WebSocket, with ?access_token=
    expect(page.locator("#estop-state")).to_have_text("off")  # GET /api/robot/state
    lab.wait_until(lambda: float(page.locator("#camera-fps").get_attribute("data-fps") or 0) > 0,
                   timeout=60, what="camera frames")  # the stream, fetched with the header
    expect(page.locator("#scene-objects li")).to_have_count(3)
    assert page.evaluate("() => window.__dialogs") == 2  # once, and once more for the wrong token
    expect(page.locator("#messages .message.error")).to_have_count(0)  # every refused request waited

    lab.reset()
    lab.create_with_keyboard(page, "with a token")
    page.keyboard.press("m")
    thumb = page.locator("#steps li.step img.thumb")
    expect(thumb).to_have_count(1)
    assert f"access_token={TOKEN}" in thumb.get_attribute("src")
    lab.wait_until(lambda: page.evaluate("() => { const i = document.querySelector('#steps img.thumb'); "
                                         "return i.complete && i.naturalWidth > 0; }"), what="the thumbnail")
    page.screenshot(path=screenshots / "51-with-token.png")

    # The token lasts for the tab: a reload asks nothing.
    page.reload(wait_until="domcontentloaded")
    expect(page.locator("#live")).to_have_text("live")
    expect(page.locator("#demos li")).to_contain_text(["with a token"])
    assert page.evaluate("() => window.__dialogs") == 0
    expect(dialog).to_be_hidden()


def test_cancelling_the_dialog_shows_the_refusal_and_the_header_button_asks_again(page):
    page.reload(wait_until="domcontentloaded")
    expect(page.locator("#token-dialog")).to_be_visible()
    page.locator("#token-cancel").click()
    errors = page.locator("#messages .message.error")
    expect(errors.first).to_contain_text("asks for its API token")
    expect(page.locator("#estop")).to_have_text("E-stop unavailable: API token needed")
    time.sleep(3)  # what polls in the background waits for the token: no flood of refusals
    expect(errors).to_have_count(1)
    button = page.locator("#token-button")
    expect(button).to_be_visible()
    button.click()
    give_token(page, TOKEN)
    expect(page.locator("#token-dialog")).to_be_hidden()
    expect(page.locator("#scene-objects li")).to_have_count(3)  # the panels reload
    expect(page.locator("#estop-state")).to_have_text("off")
    expect(page.locator("#live")).to_have_text("live")
    expect(page.locator("#estop")).to_have_text("E-STOP")
    expect(errors).to_have_count(0)  # the refusals are old news once the token is given
