"""The operator's page in a real browser (Chromium through Playwright), against a real
``cobot serve``: the keyboard-only workflow, the help overlay and error messages."""

from __future__ import annotations

import math
import re
import time

from playwright.sync_api import expect

from sim_backend.scene import BIN_POSITION, TABLE_TOP
from sim_backend.sim_panda import top_down_orientation


def wait_until(predicate, timeout=20.0, what="condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def ee_position(api):
    return api.get("/api/robot/state").json()["ee_pose"]["position"]


def move_to(api, position, orientation):
    response = api.post("/api/robot/move/pose", json={"position": list(position),
                                                      "orientation": list(orientation)})
    assert response.status_code == 200, response.text


def lego_grasp(api):
    """The oracle grasp of the lego brick (as ``SceneObject.top_down_grasp``), from the API."""
    lego = next(o for o in api.get("/api/scene/objects").json() if o["name"] == "lego")
    cx, cy, _ = lego["center"]
    height = lego["aabb_max"][2] - lego["aabb_min"][2]
    z = max(lego["aabb_max"][2] - min(0.025, 0.5 * height), TABLE_TOP + 0.014)
    yaw = lego["yaw"] + (math.pi / 2 if lego["size"][0] < lego["size"][1] else 0.0)
    return (cx, cy, z), top_down_orientation((yaw + math.pi / 2) % math.pi - math.pi / 2)


def lego_in_bin(api) -> bool:
    lego = next(o for o in api.get("/api/scene/objects").json() if o["name"] == "lego")
    x, y, z = lego["center"]
    return abs(x - BIN_POSITION[0]) < 0.13 and abs(y - BIN_POSITION[1]) < 0.13 and z < 0.08


def reset(api):
    api.post("/api/robot/estop/clear")
    api.post("/api/robot/gripper", json={"action": "open"})
    assert api.post("/api/robot/home").status_code == 200
    api.post("/api/scene/reset", json={"preset": "default"})


def create_with_keyboard(page, name):
    page.keyboard.press("n")
    expect(page.locator("#new-demo-name")).to_be_focused()
    page.keyboard.type(name)  # letters that are shortcuts too: ignored while typing
    page.keyboard.press("Enter")
    expect(page.locator("#open-demo-name")).to_contain_text(name)
    expect(page.locator("#new-demo-name")).not_to_be_focused()


def test_keyboard_only_workflow_records_replays_and_shows_the_outcome(page, api, screenshots):
    reset(api)
    expect(page.locator("#live")).to_have_text("live")
    page.screenshot(path=screenshots / "01-start.png")

    create_with_keyboard(page, "lego to bin")
    steps = page.locator("#steps li.step")
    expect(steps).to_have_count(0)  # typing "lego to bin" recorded nothing
    expect(page.locator("#demos li.open")).to_contain_text("lego to bin")

    # Jog with the keys: X with the arrows, Y with WASD, Z with R/F, yaw with Q/E.
    for key, axis, sign in (("ArrowUp", 0, 1), ("a", 1, 1), ("r", 2, 1), ("f", 2, -1)):
        before = ee_position(api)
        page.keyboard.press(key)
        wait_until(lambda: sign * (ee_position(api)[axis] - before[axis]) > 0.015,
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
    grasp, down = lego_grasp(api)
    bx, by, _ = BIN_POSITION
    plan = (((grasp[0], grasp[1], grasp[2] + 0.25), down, "m"), (grasp, down, "p"),
            ((bx, by, 0.25), top_down_orientation(0.0), "m"), ((bx, by, 0.15), top_down_orientation(0.0), "l"))
    for count, (position, orientation, key) in enumerate(plan, start=1):
        move_to(api, position, orientation)
        page.keyboard.press(key)
        expect(steps).to_have_count(count)
        if key == "p":
            assert api.get("/api/robot/state").json()["holding_object"] == "lego"
    expect(steps.locator(".action")).to_have_text(["1. move", "2. pick", "3. move", "4. place"])
    thumbnails = steps.locator("img.thumb")
    expect(thumbnails).to_have_count(4)
    wait_until(lambda: page.evaluate(
        "() => [...document.querySelectorAll('#steps img.thumb')].every(i => i.complete && i.naturalWidth > 0)"),
        what="the thumbnails to load")
    page.screenshot(path=screenshots / "02-recorded.png")

    reset(api)  # the lego back on the table, the robot at home
    page.keyboard.press("Enter")
    status = page.locator("[data-testid=run-status]")
    expect(status).to_contain_text("running")
    page.screenshot(path=screenshots / "03-replaying.png")
    expect(status).to_contain_text("succeeded", timeout=90_000)
    expect(status).to_contain_text("4 of 4 steps")
    rows = page.locator("#replay table.results tbody tr")
    expect(rows).to_have_count(4)
    expect(rows.locator("td:nth-child(4)")).to_have_text(["succeeded"] * 4)
    expect(page.locator("#messages")).to_contain_text(re.compile(r"Replay \d+ succeeded"))
    wait_until(lambda: lego_in_bin(api), timeout=5, what="the lego in the bin")
    page.screenshot(path=screenshots / "04-replayed.png")
    assert page.console.errors == []


def test_help_overlay_lists_every_shortcut_and_buttons_show_theirs(page, screenshots):
    shortcuts = page.evaluate("async () => (await import('/js/shortcuts.js')).SHORTCUTS")
    assert len(shortcuts) >= 15
    overlay = page.locator("#help")
    expect(overlay).to_be_hidden()
    page.keyboard.press("?")
    expect(overlay).to_be_visible()
    rows = overlay.locator("tbody tr")
    expect(rows).to_have_count(len(shortcuts))
    for shortcut, row in zip(shortcuts, rows.all()):
        assert row.get_attribute("data-shortcut") == shortcut["action"]
        expect(row).to_contain_text(shortcut["label"])
        assert row.locator("kbd").count() == len(shortcut["keys"])
    page.screenshot(path=screenshots / "05-help.png")
    page.keyboard.press("?")
    expect(overlay).to_be_hidden()

    actions = {s["action"] for s in shortcuts}
    for button in page.locator("button[data-action]").all():
        if button.get_attribute("data-action") in actions:
            assert re.search(r"\(.+\)$", button.get_attribute("title") or ""), button.get_attribute("data-action")
    expect(page.locator("button[data-action=record-pick]")).to_have_attribute("title", re.compile(r"\(P\)"))
    expect(page.locator("button[data-action=estop]")).to_have_attribute("title", re.compile("Escape"))
    assert page.console.errors == []


def test_a_refused_action_shows_the_servers_message(page, api, screenshots):
    create_with_keyboard(page, "refused pick")
    page.keyboard.press("p")  # a pick needs a hover step before it: 422
    message = page.locator("#messages .message.error")
    expect(message).to_contain_text("a pick step needs a step before it")
    expect(message).to_contain_text("422")
    expect(page.locator("#steps li.step")).to_have_count(0)
    page.screenshot(path=screenshots / "06-refused.png")


def test_buttons_record_edit_and_delete(page, api):
    reset(api)
    page.locator("#new-demo-name").fill("clicked")
    page.locator("#new-demo button[type=submit]").click()
    expect(page.locator("#open-demo-name")).to_contain_text("clicked")
    demo_id = int(page.locator("#demos li.open").get_attribute("data-id"))
    page.locator("button[data-action=record-move]").click()
    step = page.locator("#steps li.step")
    expect(step).to_have_count(1)
    select = step.locator("select.controller")
    select.select_option("cartesian")
    wait_until(lambda: api.get(f"/api/demonstrations/{demo_id}").json()["steps"][0]["controller"] == "cartesian",
               what="the controller change")
    select.select_option("smart_grasp")  # grasps, so refused on a move step: the page says so
    expect(page.locator("#messages .message.error").first).to_contain_text("only runs pick steps")
    expect(select).to_have_value("cartesian")
    step.locator("button", has_text="Delete").click()
    expect(step).to_have_count(0)
    page.once("dialog", lambda dialog: dialog.accept())
    page.locator("#demos li.open button", has_text="Delete").click()
    expect(page.locator(f"#demos li[data-id='{demo_id}']")).to_have_count(0)
    assert api.get(f"/api/demonstrations/{demo_id}").status_code == 404
    expect(page.locator("#open-demo-name")).to_have_text("(no demonstration open)")


def test_e_stop_from_the_keyboard_refuses_motion_until_cleared(page, api):
    page.keyboard.press("Escape")
    expect(page.locator("#estop-banner")).to_be_visible()
    assert api.post("/api/robot/jog", json={"dz": 0.01}).status_code == 409
    page.keyboard.press("r")  # a jog now is refused, and the page says why
    expect(page.locator("#messages .message.error").first).to_contain_text("emergency stop")
    page.locator("#estop-clear").click()
    expect(page.locator("#estop-banner")).to_be_hidden()
    assert api.post("/api/robot/jog", json={"dz": 0.01}).status_code == 200

