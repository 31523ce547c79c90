"""Editing steps on the page in a real browser: reorder by drag and drop, by keyboard and by the
up / down buttons; re-record a step; add an example to a pick step."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import expect


def step_ids(lab, demo_id: int) -> list[int]:
    return [s["id"] for s in lab.ok(lab.api.get(f"/api/demonstrations/{demo_id}"))["steps"]]


def record_moves(lab, name: str, count: int) -> dict:
    """A demonstration of ``count`` move steps, each 3 cm above the one before."""
    lab.reset()
    demo = lab.ok(lab.api.post("/api/demonstrations", json={"name": name}), 201)
    for _ in range(count):
        lab.ok(lab.api.post(f"/api/demonstrations/{demo['id']}/steps", json={"action": "move"}), 201)
        lab.ok(lab.api.post("/api/robot/jog", json={"dz": 0.03}))
    return lab.ok(lab.api.get(f"/api/demonstrations/{demo['id']}"))


def test_reorder_steps_by_drag_and_drop_keyboard_and_buttons(page, lab, screenshots):
    demo = record_moves(lab, "reorder", 3)
    a, b, c = step_ids(lab, demo["id"])
    lab.open_demo(page, "reorder")
    items = page.locator("#steps li.step")

    def order_is(expected):
        shown = lambda: [int(i) for i in items.evaluate_all("els => els.map(e => e.dataset.id)")]  # noqa: E731
        lab.wait_until(lambda: shown() == expected, what=f"the page to show the order {expected}")
        assert step_ids(lab, demo["id"]) == expected
        expect(items.locator(".action")).to_have_text([f"{n}. move" for n in range(1, len(expected) + 1)])

    # Drag the third step onto the top half of the first: it goes before it.
    items.nth(2).drag_to(items.nth(0), target_position={"x": 40, "y": 5})
    order_is([c, a, b])
    page.screenshot(path=screenshots / "30-reordered.png")
    # ... and the first onto the bottom half of the last: after it.
    box = items.nth(2).bounding_box()
    items.nth(0).drag_to(items.nth(2), target_position={"x": 40, "y": box["height"] - 5})
    order_is([a, b, c])

    # The keyboard: select the last step ("." twice from the first), move it up with "<".
    items.nth(0).click(position={"x": 5, "y": 5})
    expect(items.nth(0)).to_have_attribute("aria-current", "true")
    page.keyboard.press(".")
    page.keyboard.press(".")
    expect(items.nth(2)).to_have_attribute("aria-current", "true")
    page.keyboard.press("<")
    order_is([a, c, b])
    expect(page.locator(f"#steps li.step[data-id='{c}']")).to_have_attribute("aria-current", "true")
    page.keyboard.press(">")
    order_is([a, b, c])

    # The buttons, focused and pressed from the keyboard: move the first step down.
    down = items.nth(0).locator("button[data-action=step-down]")
    expect(items.nth(0).locator("button[data-action=step-up]")).to_be_disabled()
    down.focus()
    page.keyboard.press("Enter")
    order_is([b, a, c])
    expect(page.locator(f"#steps li.step[data-id='{a}'] button[data-action=step-down]")).to_be_focused()


def test_rerecord_a_step_at_the_robots_pose(page, lab):
    demo = record_moves(lab, "rerecord", 2)
    first = demo["steps"][0]
    lab.open_demo(page, "rerecord")
    lab.ok(lab.api.post("/api/robot/jog", json={"dx": 0.04}))
    now = lab.ee_position()
    assert first["ee_position"] != pytest.approx(now, abs=0.01)
    item = page.locator(f"#steps li.step[data-id='{first['id']}']")
    item.locator("button[data-action=rerecord]").click()
    expect(page.locator("#messages")).to_contain_text("Re-recorded step 1 (move)")
    step = lab.ok(lab.api.get(f"/api/demonstrations/{demo['id']}/steps/{first['id']}"))
    assert step["ee_position"] == pytest.approx(now, abs=1e-3)
    assert step["frame_id"] != first["frame_id"]

    # "c" re-records the selected step.
    page.locator(f"#steps li.step[data-id='{demo['steps'][1]['id']}']").click(position={"x": 5, "y": 5})
    lab.ok(lab.api.post("/api/robot/jog", json={"dy": 0.04}))
    now = lab.ee_position()
    page.keyboard.press("c")
    expect(page.locator("#messages")).to_contain_text("Re-recorded step 2 (move)")
    step = lab.ok(lab.api.get(f"/api/demonstrations/{demo['id']}/steps/{demo['steps'][1]['id']}"))
    assert step["ee_position"] == pytest.approx(now, abs=1e-3)


def test_add_an_example_to_a_pick_step_by_button_and_by_keyboard(page, lab, pick_and_place):
    copy = lab.ok(lab.api.post(f"/api/demonstrations/{pick_and_place['id']}/duplicate",
                               json={"name": "examples"}), 201)
    move_id, pick_id = copy["steps"][0]["id"], copy["steps"][1]["id"]
    lab.reset()
    lab.open_demo(page, "examples")
    pick = page.locator(f"#steps li.step[data-id='{pick_id}']")
    expect(pick).to_contain_text("0 extra examples")
    expect(page.locator(f"#steps li.step[data-id='{move_id}'] "
                        "button[data-action=add-example]")).to_have_count(0)
    pick.locator("button[data-action=add-example]").click()
    expect(pick).to_contain_text("1 extra example")
    page.keyboard.press("x")  # the pick step is selected
    expect(pick).to_contain_text("2 extra examples")
    assert lab.ok(lab.api.get(f"/api/demonstrations/{copy['id']}/steps/{pick_id}"))["example_count"] == 2

    page.locator(f"#steps li.step[data-id='{move_id}']").click(position={"x": 5, "y": 5})
    page.keyboard.press("x")  # not a pick step: the page says so, nothing is sent
    expect(page.locator("#messages .message.error").first).to_contain_text("is not a pick step")


def test_a_steps_controller_choice_offers_the_controllers_the_server_lists(page, lab):
    record_moves(lab, "controllers", 1)
    listed = lab.ok(lab.api.get("/api/controllers"))
    lab.open_demo(page, "controllers")
    options = page.locator("#steps li.step select.controller option")
    expect(options).to_have_text([re.compile(r"^default"), *[c["name"] for c in listed]])
    for controller in listed:
        option = page.locator(f"#steps li.step select.controller option[value='{controller['name']}']")
        expect(option).to_have_attribute("title", controller["description"])
    expect(page.locator("#steps li.step select.controller")).to_have_value("default")


def test_delete_asks_first_and_undo_puts_the_step_back_even_after_a_reload(page, lab, pick_and_place):
    copy = lab.ok(lab.api.post(f"/api/demonstrations/{pick_and_place['id']}/duplicate",
                               json={"name": "undo on the page"}), 201)
    last = copy["steps"][3]
    lab.open_demo(page, "undo on the page")
    items = page.locator("#steps li.step")
    undo = page.locator("#undo-button")
    expect(undo).to_be_disabled()
    items.nth(3).locator("button[data-action=delete-step]").click()
    page.locator("#confirm-dialog button", has_text="Delete step 4").click()
    expect(items).to_have_count(3)
    expect(undo).to_be_enabled()
    expect(undo).to_have_attribute("title", "Undo: delete step 4 (place) (U)")

    lab.open_demo(page, "undo on the page")  # a reload: the server kept the history
    expect(page.locator("#undo-button")).to_be_enabled()
    page.keyboard.press("u")
    expect(items).to_have_count(4)
    expect(page.locator("#messages")).to_contain_text("Undone: delete step 4 (place)")
    steps = lab.ok(lab.api.get(f"/api/demonstrations/{copy['id']}"))["steps"]
    assert steps[3]["action"] == "place" and steps[3]["ee_position"] == pytest.approx(last["ee_position"])
    expect(page.locator("#undo-button")).to_be_disabled()
