"""Visible bugs of the operator's page (issue 14, section 2), in a real browser: no "null" under
the replay bar, a readable Resume button, the list's step numbers in errors, a live scene panel,
"moving" while a replay moves the arm, an honest fps badge, the replay panel of the open
demonstration only, and a heat map that waits for a checkpoint instead of polling into 409s."""

from __future__ import annotations

import re
import time

from playwright.sync_api import expect

REPLAY_TIMEOUT_MS = 120_000


def luminance(css: str) -> float:
    r, g, b = (int(v) / 255 for v in re.findall(r"\d+", css)[:3])
    lin = [c / 12.92 if c <= 0.03928 else ((c + 0.055) / 1.055) ** 2.4 for c in (r, g, b)]
    return 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2]


def contrast(a: str, b: str) -> float:
    hi, lo = sorted((luminance(a), luminance(b)), reverse=True)
    return (hi + 0.05) / (lo + 0.05)


def test_a_replay_without_error_shows_no_null_and_resume_is_readable(page, lab, pick_and_place, screenshots):
    lab.reset()
    lab.open_demo(page, pick_and_place["name"])
    page.locator("#replay-speed").select_option("0.1")
    page.locator("button[data-action=replay]").click()
    status = page.locator("[data-testid=run-status]")
    expect(status).to_contain_text("running")
    page.keyboard.press("k")
    expect(status).to_contain_text("paused")
    resume = page.locator("#pause-button")
    expect(resume).to_have_text("Resume")
    colours = resume.evaluate("b => [getComputedStyle(b).color, getComputedStyle(b).backgroundColor]")
    assert contrast(*colours) >= 4.5, f"Resume is unreadable: {colours}"
    page.screenshot(path=screenshots / "70-resume.png")
    page.keyboard.press(" ")
    expect(status).to_contain_text("stopped")
    lab.wait_still(timeout=5)

    lab.reset()
    page.locator("#steps li.step").nth(0).locator("button[data-action=replay-step]").click()
    expect(status).to_contain_text("succeeded", timeout=REPLAY_TIMEOUT_MS)
    expect(page.locator("#replay")).not_to_contain_text("null")


def test_the_scene_panel_and_moving_follow_a_replay(page, lab, pick_and_place):
    lab.end_replays()
    lab.reset()
    lab.open_demo(page, pick_and_place["name"])
    before = lab.scene_object("lego")["center"]
    lego = page.locator("#scene-objects li[data-name=lego]")
    expect(lego).to_contain_text(f"({before[0]:.2f}, {before[1]:.2f})")
    page.locator("#replay-speed").select_option("0.5")
    page.locator("button[data-action=replay]").click()
    status = page.locator("[data-testid=run-status]")
    expect(status).to_contain_text("running")
    seen = []
    while "running" in (status.text_content() or "") and len(seen) < 600:
        seen.append(page.locator("#moving").text_content())
        time.sleep(0.1)
    expect(status).to_contain_text("succeeded", timeout=REPLAY_TIMEOUT_MS)
    stills = seen.count("no")
    assert seen and stills <= 1, f"'moving: no' while the replay ran: {stills} of {len(seen)}"
    lab.wait_until(lab.lego_in_bin, timeout=5, what="the lego in the bin")
    after = lab.scene_object("lego")["center"]
    expect(lego).to_contain_text(f"({after[0]:.2f}, {after[1]:.2f})", timeout=5000)  # no reload, no click


def test_the_fps_badge_never_shows_more_frames_than_the_camera_sends(page, lab):
    lab.wait_until(lambda: float(page.locator("#camera-fps").get_attribute("data-fps") or 0) > 0,
                   timeout=60, what="camera frames")
    readings = []
    for _ in range(16):
        readings.append(float(page.locator("#camera-fps").get_attribute("data-fps")))
        time.sleep(0.25)
    assert max(readings) <= 15 * 1.15, readings  # the camera sends 15 fps (COBOT_CAMERA_FPS)
    assert min(readings) > 0


def test_the_replay_panel_shows_the_open_demonstrations_runs_only(page, lab, pick_and_place):
    other = lab.ok(lab.api.post(f"/api/demonstrations/{pick_and_place['id']}/duplicate",
                                json={"name": "never replayed"}), 201)
    lab.end_replays()
    lab.reset()
    lab.open_demo(page, pick_and_place["name"])
    page.locator("#steps li.step").nth(0).locator("button[data-action=replay-step]").click()
    status = page.locator("[data-testid=run-status]")
    expect(status).to_contain_text("succeeded", timeout=REPLAY_TIMEOUT_MS)
    page.locator("#demos button.link", has_text="never replayed").click()
    expect(page.locator("#open-demo-name")).to_contain_text("never replayed")
    expect(status).to_have_count(0)
    expect(page.locator("#replay")).to_have_text("No replay yet.")
    expect(page.locator("#replay-history")).to_contain_text("No replays of this demonstration yet")
    page.once("dialog", lambda dialog: dialog.accept())
    page.locator("#demos li.open button", has_text="Delete").click()
    expect(page.locator(f"#demos li[data-id='{other['id']}']")).to_have_count(0)
    expect(page.locator("#replay")).to_have_text("No replay yet.")


def test_the_heat_map_waits_for_a_checkpoint_instead_of_asking_for_refusals(page, lab, pick_and_place):
    lab.ok(lab.api.post(f"/api/demonstrations/{pick_and_place['id']}/duplicate",
                        json={"name": "untrained heat map"}), 201)
    lab.open_demo(page, "untrained heat map")
    refused = []
    page.on("response", lambda r: refused.append(r.url) if "/heatmap" in r.url and r.status >= 400 else None)
    page.keyboard.press("h")
    note = page.locator("[data-testid=heatmap-note]")
    expect(note).to_contain_text("has no trained weights yet")
    time.sleep(4.5)
    assert refused == [], f"heat maps asked for and refused: {len(refused)}"
