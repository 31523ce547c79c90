"""The page's safety in a real browser (issue 14, section 1): the stop keys act whatever has the
focus, Enter never presses a button that moves the robot, the E-STOP stays in sight at 1024x768
and says when it cannot work, Escape closes what is open, re-recording a pick's hover warns and
retrains the pick, Home / Retract, and jogging that counts every press and follows a held key."""

from __future__ import annotations

import re
import time

import pytest
from playwright.sync_api import expect

REPLAY_TIMEOUT_MS = 120_000


def end_replays(lab, demo) -> None:
    """Whatever an earlier test left running or paused ends here."""
    for run in lab.replays(demo["id"]):
        if run["status"] in ("running", "paused"):
            lab.api.post(f"/api/replays/{run['id']}/stop")
    lab.api.post("/api/robot/stop")


def open_for_replay(page, lab, demo) -> None:
    end_replays(lab, demo)
    lab.reset()
    lab.open_demo(page, demo["name"])
    page.locator("#replay-speed").select_option("0.1")


def run_status(page):
    return page.locator("[data-testid=run-status]")


def test_space_after_clicking_replay_stops_it_instead_of_starting_another(page, lab, pick_and_place):
    open_for_replay(page, lab, pick_and_place)
    before = len(lab.replays(pick_and_place["id"]))
    page.locator("button[data-action=replay]").click()
    expect(run_status(page)).to_contain_text("running")
    lab.wait_until(lambda: lab.state()["moving"], what="the arm to move")
    page.keyboard.press(" ")
    expect(run_status(page)).to_contain_text("stopped")
    runs = lab.replays(pick_and_place["id"])
    assert len(runs) == before + 1, "Space started another replay"
    assert runs[0]["status"] == "stopped"
    lab.wait_still(timeout=5)


def test_space_during_a_step_replay_started_by_its_button_stops_the_arm(page, lab, pick_and_place):
    open_for_replay(page, lab, pick_and_place)
    lab.ok(lab.api.post("/api/robot/jog", json={"dz": -0.1, "dx": 0.1}))  # step 3 is far from here
    page.locator("#steps li.step").nth(2).locator("button[data-action=replay-step]").click()
    expect(run_status(page)).to_contain_text("(step 3 only)")
    lab.wait_until(lambda: lab.state()["moving"], what="the arm to move")
    page.keyboard.press(" ")
    expect(run_status(page)).to_contain_text("stopped")
    lab.wait_still(timeout=3)
    expect(page.locator("#messages")).not_to_contain_text("busy")


def test_k_pauses_a_replay_whatever_was_clicked_last(page, lab, pick_and_place):
    open_for_replay(page, lab, pick_and_place)
    page.locator("button[data-action=replay]").click()
    expect(run_status(page)).to_contain_text("running")
    page.locator("#heatmap-toggle").click()  # focus would stay on this button
    page.keyboard.press("k")
    expect(run_status(page)).to_contain_text("paused")
    page.keyboard.press(" ")
    expect(run_status(page)).to_contain_text("stopped")


def test_enter_replays_after_a_click_and_never_presses_a_focused_motion_button(page, lab, pick_and_place):
    open_for_replay(page, lab, pick_and_place)
    toggle = page.locator("#heatmap-toggle")
    toggle.click()
    expect(toggle).to_have_attribute("aria-pressed", "true")
    page.keyboard.press("Enter")  # the replay shortcut, not a second press of the heat-map button
    expect(run_status(page)).to_contain_text("running")
    expect(toggle).to_have_attribute("aria-pressed", "true")
    page.keyboard.press(" ")
    expect(run_status(page)).to_contain_text("stopped")
    lab.wait_still(timeout=5)

    runs = len(lab.replays(pick_and_place["id"]))
    before = lab.ee_position()
    page.locator("button[data-action='jog-z+']").focus()  # reached with Tab, say
    page.keyboard.press("Enter")
    page.locator("#steps li.step").nth(0).locator("button[data-action=replay-step]").focus()
    page.keyboard.press("Enter")
    time.sleep(1.0)
    assert lab.ee_position() == pytest.approx(before, abs=1e-3), "Enter pressed a button that moves the robot"
    assert len(lab.replays(pick_and_place["id"])) == runs


def test_the_e_stop_stays_in_sight_at_1024x768_beside_two_columns(page, lab, pick_and_place, screenshots):
    page.set_viewport_size({"width": 1024, "height": 768})
    lab.open_demo(page, pick_and_place["name"])
    estop = page.locator("#estop")

    def in_sight() -> bool:
        box = estop.bounding_box()
        return (box is not None and box["y"] >= 0 and box["y"] + box["height"] <= 768 and
                page.evaluate("() => { const b = document.querySelector('#estop').getBoundingClientRect();"
                              " return document.elementFromPoint(b.x + b.width / 2, b.y + b.height / 2)"
                              "?.closest('#estop') !== null; }"))

    assert in_sight()
    camera, steps = page.locator("#camera-panel").bounding_box(), page.locator("#steps-panel").bounding_box()
    assert steps["x"] >= camera["x"] + camera["width"] - 1, "the steps are not beside the camera"
    assert camera["y"] < 768 and steps["y"] < 768
    assert page.evaluate("() => document.documentElement.scrollWidth") <= 1024
    for selector in ("#jog", "button[data-action=replay]", "#steps li.step >> nth=3"):
        page.locator(selector).scroll_into_view_if_needed()
        assert in_sight(), f"the E-STOP scrolled away with {selector} in view"
    page.locator("#steps li.step").nth(3).scroll_into_view_if_needed()
    expect(page.locator("button[data-action=replay]")).to_be_in_viewport()  # the replay bar sticks too
    page.evaluate("() => window.scrollTo(0, document.body.scrollHeight)")
    assert in_sight(), "the E-STOP scrolled away at the bottom of the page"
    page.screenshot(path=screenshots / "60-1024x768-scrolled.png")
    estop.click()
    expect(page.locator("#estop-banner")).to_be_visible()
    page.locator("#estop-clear").click()
    expect(page.locator("#estop-banner")).to_be_hidden()


def test_the_e_stop_says_it_cannot_work_while_the_server_is_unreachable(browser, live_server_factory,
                                                                       screenshots):
    from server.process import ServerProcess
    from tests.ui.conftest import Console

    first = live_server_factory()
    again = ServerProcess(first.env["COBOT_DATA_DIR"], {"COBOT_AUTO_TRAIN": "false"})
    again.port, again.url, again.env["COBOT_PORT"] = first.port, first.url, str(first.port)  # a restart
    page = browser.new_page(viewport={"width": 1440, "height": 900})
    console = Console(page)
    try:
        page.goto(first.url + "/", wait_until="domcontentloaded")
        estop = page.locator("#estop")
        expect(page.locator("#live")).to_have_text("live")
        expect(estop).to_have_text("E-STOP")
        red = estop.evaluate("b => getComputedStyle(b).backgroundColor")
        first.kill()
        expect(estop).to_have_text(re.compile("E-stop unavailable: server unreachable"), timeout=10_000)
        assert estop.evaluate("b => getComputedStyle(b).backgroundColor") != red  # greyed
        page.keyboard.press("Escape")
        pinned = page.locator("#messages .message.pinned")
        expect(pinned).to_have_count(1)
        expect(pinned).to_contain_text("did not reach the robot")
        for _ in range(6):  # more failures do not push it away
            page.locator("button[data-action=scene-reset]").click()
        expect(pinned).to_have_count(1)
        first_message = page.locator("#messages .message").first
        expect(first_message).to_contain_text("did not reach the robot")
        resets = page.locator("#messages .message", has_text="Could not reset the scene")
        expect(resets).to_have_count(1)  # merged
        expect(resets.locator(".count")).to_have_text("×6")
        page.screenshot(path=screenshots / "61-estop-unavailable.png")

        again.start()
        expect(page.locator("#live")).to_have_text("live", timeout=30_000)
        expect(estop).to_have_text("E-STOP")
        expect(page.locator("#messages .message.error")).to_have_count(0)  # stale errors cleared
    finally:
        page.close()
        again.stop()
    assert [e for e in console.errors if "net::ERR_" not in e] == []  # the server was killed


def test_escape_closes_the_help_and_motion_keys_do_nothing_behind_it(page, lab, api):
    lab.reset()
    page.keyboard.press("?")
    help_overlay = page.locator("#help")
    expect(help_overlay).to_be_visible()
    before = lab.ee_position()
    for key in ("r", "ArrowUp", "g", "m", "Enter"):
        page.keyboard.press(key)
    time.sleep(1.0)
    assert lab.ee_position() == pytest.approx(before, abs=1e-3), "a key moved the robot behind the help"
    assert lab.state()["gripper_width"] > 0.07
    page.keyboard.press("Escape")
    expect(help_overlay).to_be_hidden()
    expect(page.locator("#estop-banner")).to_be_visible()  # Escape is the e-stop as well
    assert api.get("/api/robot/state").json()["estop_engaged"] is True
    page.locator("#estop-clear").click()
    expect(page.locator("#estop-banner")).to_be_hidden()


def test_escape_closes_a_confirmation_dialog_without_deleting(page, lab, pick_and_place):
    copy = lab.ok(lab.api.post(f"/api/demonstrations/{pick_and_place['id']}/duplicate",
                               json={"name": "confirm delete"}), 201)
    lab.open_demo(page, "confirm delete")
    page.locator("#steps li.step").nth(3).locator("button[data-action=delete-step]").click()
    dialog = page.locator("#confirm-dialog")
    expect(dialog).to_be_visible()
    expect(dialog).to_contain_text("Delete step 4?")
    page.keyboard.press("Escape")
    expect(dialog).to_be_hidden()
    expect(page.locator("#steps li.step")).to_have_count(4)
    assert len(lab.ok(lab.api.get(f"/api/demonstrations/{copy['id']}"))["steps"]) == 4
    page.locator("#estop-clear").click()


def test_rerecording_the_hover_of_a_pick_warns_and_retrains_the_pick(page, lab, pick_and_place):
    copy = lab.ok(lab.api.post(f"/api/demonstrations/{pick_and_place['id']}/duplicate",
                               json={"name": "hover rerecord"}), 201)
    hover, pick = copy["steps"][:2]
    lab.reset()
    lab.open_demo(page, "hover rerecord")
    lab.move_to([hover["ee_position"][0] + 0.05, *hover["ee_position"][1:]], hover["ee_orientation"])
    item = page.locator(f"#steps li.step[data-id='{hover['id']}']")
    item.locator("button[data-action=rerecord]").click()
    dialog = page.locator("#confirm-dialog")
    expect(dialog).to_be_visible()
    expect(dialog).to_contain_text("step 2 (pick)")
    expect(dialog).to_contain_text("5.0 cm")
    page.locator("#confirm-dialog button", has_text="Cancel").click()
    expect(dialog).to_be_hidden()
    step = lab.ok(lab.api.get(f"/api/demonstrations/{copy['id']}/steps/{hover['id']}"))
    assert step["ee_position"] == pytest.approx(hover["ee_position"], abs=1e-4)  # nothing changed

    page.keyboard.press(",")  # the pick is selected: "," selects its hover, "c" re-records it
    page.keyboard.press("c")
    expect(dialog).to_be_visible()
    page.locator("#confirm-dialog button", has_text="Re-record and retrain step 2").click()
    expect(page.locator("#messages")).to_contain_text("step 2 (pick) retrains from the new hover frame",
                                                      timeout=20_000)
    step = lab.ok(lab.api.get(f"/api/demonstrations/{copy['id']}/steps/{hover['id']}"))
    assert step["ee_position"][0] == pytest.approx(hover["ee_position"][0] + 0.05, abs=2e-3)
    runs = lab.ok(lab.api.get(f"/api/training-runs?step_id={pick['id']}"))["items"]
    assert runs and runs[0]["status"] in ("queued", "running")
    lab.ok(lab.api.post(f"/api/training-runs/{runs[0]['id']}/cancel"))


def test_home_and_retract_buttons(page, lab, pick_and_place):
    end_replays(lab, pick_and_place)
    lab.reset()
    home = lab.state()["joint_positions"]
    lab.ok(lab.api.post("/api/robot/jog", json={"dx": 0.08, "dz": -0.1}))
    lab.ok(lab.api.post("/api/robot/jog", json={"dz": -0.08}))
    low = lab.ee_position()
    page.locator("button[data-action=retract]").click()
    lab.wait_until(lambda: lab.ee_position()[2] > low[2] + 0.14, timeout=30, what="the retract")
    lab.wait_still()
    up = lab.ee_position()
    assert up[:2] == pytest.approx(low[:2], abs=2e-3)  # straight up
    page.locator("button[data-action=home]").click()
    lab.wait_until(lambda: lab.state()["joint_positions"] == pytest.approx(home, abs=0.01), what="home")


def test_quick_presses_each_jog_one_step(page, lab, pick_and_place):
    end_replays(lab, pick_and_place)
    lab.reset()
    start = lab.ee_position()
    for _ in range(3):
        page.keyboard.press("f")
    lab.wait_until(lambda: lab.ee_position()[2] < start[2] - 0.055, what="three steps down")
    lab.wait_still()
    time.sleep(0.5)
    assert lab.ee_position()[2] == pytest.approx(start[2] - 0.06, abs=0.004)


def test_holding_a_key_or_button_jogs_until_it_is_released(browser, live_server_factory):
    """On a server whose simulation runs in real time, as an operator's does."""
    import httpx

    from tests.ui.conftest import Console, Lab

    server = live_server_factory()
    page = browser.new_page(viewport={"width": 1440, "height": 900})
    console = Console(page)
    with httpx.Client(base_url=server.url, timeout=60.0) as client:
        lab = Lab(client)
        try:
            page.goto(server.url + "/", wait_until="domcontentloaded")
            page.wait_for_selector("body[data-ready=true]")
            lab.reset()
            start = lab.ee_position()
            page.keyboard.down("f")
            time.sleep(3.0)
            held = lab.ee_position()
            page.keyboard.up("f")
            assert held[2] < start[2] - 0.03, "holding the key moved no more than one step"
            lab.wait_still(timeout=3)
            stopped = lab.ee_position()
            time.sleep(0.8)
            assert lab.ee_position() == pytest.approx(stopped, abs=1e-3), "the arm went on after the release"
            assert stopped[2] - held[2] > -0.02, "the arm went on for long after the release"

            button = page.locator("button[data-action='jog-z+']")
            box = button.bounding_box()
            page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
            page.mouse.down()
            time.sleep(3.0)
            page.mouse.up()
            lab.wait_still(timeout=3)
            top = lab.ee_position()
            assert top[2] > stopped[2] + 0.03, "holding the button moved no more than one step"

            # The jog speed: at 10 % instead of 25 % the same hold goes less far.
            page.locator("#jog-speed").select_option("0.1")
            page.keyboard.down("f")
            time.sleep(3.0)
            page.keyboard.up("f")
            lab.wait_still(timeout=3)
            slow = top[2] - lab.ee_position()[2]
            assert 0.005 < slow < 0.8 * (start[2] - stopped[2]), "the jog speed made no difference"
        finally:
            page.close()
    assert console.errors == []
