"""The operator's page in a real browser (Chromium through Playwright), against a real
``cobot serve``: the keyboard-only workflow, the help overlay and error messages, the e-stop.
(Every test's page must log no errors: the ``page`` fixture checks.)"""

from __future__ import annotations

import re

from playwright.sync_api import expect


def test_keyboard_only_workflow_records_replays_and_shows_the_outcome(page, api, lab, screenshots):
    wait_until = lab.wait_until
    lab.reset()
    expect(page.locator("#live")).to_have_text("live")
    page.screenshot(path=screenshots / "01-start.png")

    lab.create_with_keyboard(page, "lego to bin")
    steps = page.locator("#steps li.step")
    expect(steps).to_have_count(0)  # typing "lego to bin" recorded nothing
    expect(page.locator("#demos li.open")).to_contain_text("lego to bin")

    # Jog with the keys: X with the arrows, Y with WASD, Z with R/F, yaw with Q/E.
    for key, axis, sign in (("ArrowUp", 0, 1), ("a", 1, 1), ("r", 2, 1), ("f", 2, -1)):
        before = lab.ee_position()
        page.keyboard.press(key)
        wait_until(lambda: sign * (lab.ee_position()[axis] - before[axis]) > 0.015,  # noqa: B023 - polled now
                   what=f"the jog of {key}")
        wait_until(lambda: not api.get("/api/robot/state").json()["moving"], what="the jog to end")
    yaw_before = api.get("/api/robot/state").json()["ee_pose"]["rpy"][2]
    page.keyboard.press("q")
    wait_until(lambda: abs(api.get("/api/robot/state").json()["ee_pose"]["rpy"][2] - yaw_before) > 0.05,
               what="the yaw jog")
    wait_until(lambda: not api.get("/api/robot/state").json()["moving"], what="the jog to end")
    expect(page.locator("#ee")).not_to_have_text("–")
    gripper = lambda: api.get("/api/robot/state").json()["gripper_width"]  # noqa: E731
    page.keyboard.press("g")  # open: closes it
    wait_until(lambda: gripper() < 0.01, what="the gripper to close")
    expect(page.locator("#gripper")).to_contain_text(re.compile(r"^\d\.\d mm"))
    page.keyboard.press("g")
    wait_until(lambda: gripper() > 0.07, what="the gripper to open")

    # Record move / pick / move / place, placing the robot through the API between key presses.
    keys = {"move": "m", "pick": "p", "place": "l"}
    for count, (position, orientation, action) in enumerate(lab.pick_and_place_plan(), start=1):
        key = keys[action]
        lab.move_to(position, orientation)
        page.keyboard.press(key)
        expect(steps).to_have_count(count)
        if key == "p":
            assert api.get("/api/robot/state").json()["holding_object"] == "lego"
    expect(steps.locator(".action")).to_have_text(["1. move", "2. pick", "3. move", "4. place"])
    thumbnails = steps.locator("img.thumb")
    expect(thumbnails).to_have_count(4)
    wait_until(lambda: page.evaluate(
        "() => [...document.querySelectorAll('#steps img.thumb')]"
        ".every(i => i.complete && i.naturalWidth > 0)"),
        what="the thumbnails to load")
    page.screenshot(path=screenshots / "02-recorded.png")

    lab.reset()  # the lego back on the table, the robot at home
    page.keyboard.press("Enter")
    status = page.locator("[data-testid=run-status]")
    expect(status).to_contain_text("running")
    expect(page.locator("#steps li.step.running [data-testid=step-pointer]")).to_have_count(1, timeout=15_000)
    page.screenshot(path=screenshots / "03-replaying.png")
    expect(status).to_contain_text("succeeded", timeout=90_000)
    expect(status).to_contain_text("4 of 4 steps")
    rows = page.locator("#replay table.results tbody tr")
    expect(rows).to_have_count(4)
    expect(rows.locator("td:nth-child(4)")).to_have_text(["succeeded"] * 4)
    expect(page.locator("#messages")).to_contain_text(re.compile(r"Replay \d+ succeeded"))
    wait_until(lab.lego_in_bin, timeout=5, what="the lego in the bin")
    expect(page.locator("#steps li.step.running")).to_have_count(0)
    expect(page.locator("[data-testid=replay-stats]")).to_contain_text("1 of 1 full replays succeeded")
    expect(page.locator("#replay-history li")).to_have_count(1)
    page.screenshot(path=screenshots / "04-replayed.png")


def test_help_overlay_lists_every_shortcut_and_buttons_show_theirs(page, screenshots):
    shortcuts = page.evaluate("async () => (await import('/js/shortcuts.js')).SHORTCUTS")
    assert len(shortcuts) >= 15
    overlay = page.locator("#help")
    expect(overlay).to_be_hidden()
    page.keyboard.press("?")
    expect(overlay).to_be_visible()
    rows = overlay.locator("tbody tr")
    expect(rows).to_have_count(len(shortcuts))
    for shortcut, row in zip(shortcuts, rows.all(), strict=True):
        assert row.get_attribute("data-shortcut") == shortcut["action"]
        expect(row).to_contain_text(shortcut["label"])
        assert row.locator("kbd").count() == len(shortcut["keys"])
    page.screenshot(path=screenshots / "05-help.png")
    page.keyboard.press("?")
    expect(overlay).to_be_hidden()

    actions = {s["action"] for s in shortcuts}
    for button in page.locator("button[data-action]").all():
        if button.get_attribute("data-action") in actions:
            assert re.search(r"\(.+\)$", button.get_attribute("title") or ""), \
                button.get_attribute("data-action")
    expect(page.locator("button[data-action=record-pick]")).to_have_attribute("title", re.compile(r"\(P\)"))
    expect(page.locator("button[data-action=estop]")).to_have_attribute("title", re.compile("Escape"))


def test_a_refused_action_shows_the_servers_message(page, lab, screenshots):
    lab.create_with_keyboard(page, "refused pick")
    page.keyboard.press("p")  # a pick needs a hover step before it: 422
    message = page.locator("#messages .message.error")
    expect(message).to_contain_text("a pick step needs a step before it")
    expect(message).not_to_contain_text("422")  # an operator's words: no status codes, no variable names
    expect(message).not_to_contain_text("p_hover")
    expect(page.locator("#steps li.step")).to_have_count(0)
    page.screenshot(path=screenshots / "06-refused.png")


def test_buttons_record_edit_and_delete(page, api, lab):
    wait_until = lab.wait_until
    lab.reset()
    page.locator("#new-demo-name").fill("clicked")
    page.locator("#new-demo button[type=submit]").click()
    expect(page.locator("#open-demo-name")).to_contain_text("clicked")
    demo_id = int(page.locator("#demos li.open").get_attribute("data-id"))
    page.locator("button[data-action=record-move]").click()
    step = page.locator("#steps li.step")
    expect(step).to_have_count(1)
    select = step.locator("select.controller")
    select.select_option("cartesian")
    wait_until(lambda: api.get(f"/api/demonstrations/{demo_id}").json()["steps"][0]["controller"]
               == "cartesian",
               what="the controller change")
    select.select_option("smart_grasp")  # grasps, so refused on a move step: the page says so
    expect(page.locator("#messages .message.error").first).to_contain_text("only runs pick steps")
    expect(select).to_have_value("cartesian")
    step.locator("button", has_text="Delete").click()
    page.locator("#confirm-dialog button", has_text="Delete step 1").click()  # asked first
    expect(step).to_have_count(0)
    page.once("dialog", lambda dialog: dialog.accept())
    page.locator("#demos li.open button", has_text="Delete").click()
    expect(page.locator(f"#demos li[data-id='{demo_id}']")).to_have_count(0)
    assert api.get(f"/api/demonstrations/{demo_id}").status_code == 404
    expect(page.locator("#open-demo-name")).to_have_text("(no demonstration open)")


def test_e_stop_from_the_keyboard_refuses_motion_until_released(page, api):
    expect(page.locator("#estop-state")).to_have_text("off")
    page.keyboard.press("Escape")
    expect(page.locator("#estop-banner")).to_be_visible()
    expect(page.locator("#estop-state")).to_have_text("ENGAGED")
    assert api.get("/api/robot/state").json()["estop_engaged"] is True
    assert api.post("/api/robot/jog", json={"dz": 0.01}).status_code == 409
    # pinned on top
    expect(page.locator("#messages .message.pinned")).to_contain_text("Emergency stop engaged")
    page.keyboard.press("r")  # a jog now is refused, and the page says why (under the pinned one)
    expect(page.locator("#messages-list .message.error").first).to_contain_text("emergency stop")
    expect(page.locator("#messages-list .message.error").first).not_to_contain_text("/api/")
    expect(page.locator("#estop-clear")).to_have_text("Release e-stop")
    page.locator("#estop-clear").click()
    expect(page.locator("#estop-banner")).to_be_hidden()
    expect(page.locator("#estop-state")).to_have_text("off")
    expect(page.locator("#messages .message.pinned")).to_have_count(0)
    assert api.post("/api/robot/jog", json={"dz": 0.01}).status_code == 200



def test_an_e_stop_engaged_elsewhere_shows_on_the_page(page, api):
    """The e-stop state comes with the live robot state: another client's e-stop shows too."""
    api.post("/api/robot/estop")
    expect(page.locator("#estop-banner")).to_be_visible()
    expect(page.locator("#estop-clear")).to_be_visible()
    api.post("/api/robot/estop/clear")
    expect(page.locator("#estop-banner")).to_be_hidden()
