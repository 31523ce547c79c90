"""Replays from the page in a real browser: the e-stop from the keyboard during a replay, pause
and resume, replaying one step, and a missed pick's "add a demonstration" prompt."""

from __future__ import annotations

import time

import pytest
from playwright.sync_api import expect

REPLAY_TIMEOUT_MS = 120_000


def start_replay(page, lab, demo, speed: str = "0.25"):
    lab.reset()
    lab.open_demo(page, demo["name"])
    page.locator("#replay-speed").select_option(speed)
    page.locator("button[data-action=replay]").click()
    status = page.locator("[data-testid=run-status]")
    expect(status).to_contain_text("running")
    lab.wait_until(lambda: lab.state()["moving"], what="the arm to move")
    return status


def test_e_stop_from_the_keyboard_during_a_replay_stops_the_arm(page, lab, pick_and_place, screenshots):
    status = start_replay(page, lab, pick_and_place)
    page.keyboard.press("Escape")
    expect(status).to_contain_text("stopped")
    expect(page.locator("#estop-banner")).to_be_visible()
    # the page hears of the end from the events, a moment before the run's row says so
    run = lab.wait_until(lambda: (r := lab.replays(pick_and_place["id"])[0])["status"] != "running" and r,
                         timeout=10, what="the run's row to end")
    assert run["status"] == "stopped" and len(run["results"]) < 4, run
    state = lab.state()
    assert state["estop_engaged"] is True and state["moving"] is False
    time.sleep(0.5)
    assert lab.state()["joint_positions"] == pytest.approx(state["joint_positions"], abs=1e-3)
    page.screenshot(path=screenshots / "20-estopped-replay.png")
    page.locator("#estop-clear").click()
    expect(page.locator("#estop-banner")).to_be_hidden()


def test_pause_and_resume_a_replay_from_the_keyboard(page, lab, pick_and_place, screenshots):
    status = start_replay(page, lab, pick_and_place)
    pause = page.locator("#pause-button")
    expect(pause).to_have_text("Pause")
    page.keyboard.press("k")
    expect(status).to_contain_text("paused")
    expect(pause).to_have_text("Resume")
    run_id = lab.replays(pick_and_place["id"])[0]["id"]
    assert lab.ok(lab.api.get(f"/api/replays/{run_id}"))["status"] == "paused"
    lab.wait_still(timeout=10)
    held = lab.state()["joint_positions"]
    time.sleep(0.5)
    assert lab.state()["joint_positions"] == pytest.approx(held, abs=1e-3)  # it holds while paused
    page.screenshot(path=screenshots / "21-paused.png")

    page.keyboard.press("k")
    expect(status).not_to_contain_text("paused")
    expect(pause).to_have_text("Pause")
    expect(status).to_contain_text("succeeded", timeout=REPLAY_TIMEOUT_MS)
    expect(status).to_contain_text("4 of 4 steps")
    lab.wait_until(lab.lego_in_bin, timeout=5, what="the lego in the bin")


def test_replaying_one_step_from_its_button_and_from_the_keyboard(page, lab, pick_and_place):
    steps = pick_and_place["steps"]
    lab.reset()
    lab.open_demo(page, pick_and_place["name"])
    items = page.locator("#steps li.step")
    items.nth(0).locator("button[data-action=replay-step]").click()
    status = page.locator("[data-testid=run-status]")
    expect(status).to_contain_text("(step 1 only)")
    expect(status).to_contain_text("succeeded", timeout=REPLAY_TIMEOUT_MS)
    expect(status).to_contain_text("1 of 1 steps")
    run = lab.replays(pick_and_place["id"])[0]
    assert run["step_indices"] == [0] and [r["step_id"] for r in run["results"]] == [steps[0]["id"]]
    assert lab.ee_position() == pytest.approx(steps[0]["ee_position"], abs=0.01)

    # The pick step is selected when the demonstration opens; "." selects the next, "o" replays it.
    expect(items.nth(1)).to_have_attribute("aria-current", "true")
    page.keyboard.press(".")
    expect(items.nth(2)).to_have_attribute("aria-current", "true")
    page.keyboard.press("o")
    expect(status).to_contain_text("(step 3 only)")
    expect(status).to_contain_text("succeeded", timeout=REPLAY_TIMEOUT_MS)
    run = lab.replays(pick_and_place["id"])[0]
    assert [r["step_id"] for r in run["results"]] == [steps[2]["id"]]
    assert lab.ee_position() == pytest.approx(steps[2]["ee_position"], abs=0.01)


def test_a_missed_pick_asks_for_a_demonstration_and_its_button_adds_an_example(page, lab, pick_and_place,
                                                                               screenshots):
    copy = lab.ok(lab.api.post(f"/api/demonstrations/{pick_and_place['id']}/duplicate",
                               json={"name": "missed pick"}), 201)
    pick_id = copy["steps"][1]["id"]
    lab.reset()
    lab.ok(lab.api.delete("/api/scene/objects/lego"), 204)  # nothing to grasp: the pick misses
    lab.open_demo(page, "missed pick")
    page.locator("button[data-action=replay]").click()
    status = page.locator("[data-testid=run-status]")
    expect(status).to_contain_text("failed", timeout=REPLAY_TIMEOUT_MS)
    expect(page.locator("#replay .error-text")).to_contain_text("step 2 (pick) missed")  # the list's number
    missed = page.locator(f"#replay tr[data-step-id='{pick_id}']")
    expect(missed.locator("td:nth-child(4)")).to_have_text("missed")
    expect(missed).to_contain_text("missed, add a demonstration")
    expect(page.locator(f"#steps li.step[data-id='{pick_id}']")).to_contain_text("missed on replay")
    page.screenshot(path=screenshots / "22-missed.png")

    lab.reset()
    missed.locator("button[data-action=add-example]").click()
    expect(page.locator("#messages")).to_contain_text("Added an example to step 2 (pick)")
    step = lab.ok(lab.api.get(f"/api/demonstrations/{copy['id']}/steps/{pick_id}"))
    assert step["example_count"] == 1 and step["wants_example"] is False
    item = page.locator(f"#steps li.step[data-id='{pick_id}']")
    expect(item).to_contain_text("1 extra example")
    expect(item).not_to_contain_text("missed on replay")
