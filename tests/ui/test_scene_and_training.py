"""The scene panel, the heat-map overlay on the live camera and the training panel of a pick
step, in a real browser (a tiny model is trained through the API)."""

from __future__ import annotations

import pytest
from playwright.sync_api import expect

TRAINING_TIMEOUT_MS = 180_000


def loaded(page, selector: str) -> bool:
    return page.evaluate("s => { const i = document.querySelector(s); "
                         "return !!i && !i.hidden && i.complete && i.naturalWidth > 0; }", selector)


def test_randomise_an_object_and_reset_the_scene(page, lab, screenshots):
    lab.reset()
    page.reload(wait_until="domcontentloaded")
    page.wait_for_selector("body[data-ready=true]")
    listed = page.locator("#scene-objects li")
    expect(listed).to_have_count(len(lab.ok(lab.api.get("/api/scene/objects"))))
    page.locator("#scene-object").select_option("lego")
    before = lab.scene_object("lego")
    page.locator("button[data-action=scene-randomise]").click()
    expect(page.locator("#messages")).to_contain_text("Moved lego to")
    after = lab.scene_object("lego")
    assert after["center"][:2] != before["center"][:2]
    x, y = after["center"][:2]
    expect(page.locator("#scene-objects li[data-name=lego]")).to_contain_text(f"({x:.2f}, {y:.2f})")

    page.locator("#scene-object").blur()  # back to the shortcuts
    page.keyboard.press("z")
    lab.wait_until(lambda: lab.scene_object("lego")["center"][:2] != after["center"][:2], what="another move")
    page.screenshot(path=screenshots / "40-scene.png")

    page.locator("#scene-preset").select_option("single")
    page.locator("button[data-action=scene-reset]").click()
    expect(listed).to_have_count(1)
    assert [o["name"] for o in lab.ok(lab.api.get("/api/scene/objects"))] == ["lego"]
    lab.reset()


def test_heat_map_overlay_and_training_panel_of_a_pick_step(page, lab, pick_and_place, tiny_training,
                                                            screenshots):
    copy = lab.ok(lab.api.post(f"/api/demonstrations/{pick_and_place['id']}/duplicate",
                               json={"name": "heat map"}), 201)
    hover, pick = copy["steps"][:2]
    lab.reset()
    lab.move_to(hover["ee_position"], hover["ee_orientation"])  # the camera sees the lego
    lab.open_demo(page, "heat map")
    expect(page.locator("#training-step")).to_contain_text("step 2 (pick)")
    expect(page.locator("[data-testid=training-status]")).to_have_text("Not trained yet: press Retrain.")
    lab.wait_until(lambda: loaded(page, "#dataset-preview"), what="the dataset preview")

    # No model yet: the overlay says why instead.
    toggle = page.locator("#heatmap-toggle")
    page.keyboard.press("h")
    expect(toggle).to_have_attribute("aria-pressed", "true")
    note = page.locator("[data-testid=heatmap-note]")
    expect(note).to_contain_text("has no trained weights yet")
    expect(page.locator("#heatmap")).to_be_hidden()

    # A tiny model, trained through the API: the panel follows it live, then the overlay shows.
    run = lab.ok(lab.api.post(f"/api/demonstrations/{copy['id']}/steps/{pick['id']}/train",
                              json={"config": tiny_training}), 202)
    status = page.locator("[data-testid=training-status]")
    expect(status).to_contain_text(f"Run {run['id']}")
    expect(status).to_contain_text("succeeded", timeout=TRAINING_TIMEOUT_MS)
    iterations = tiny_training["iterations"]
    expect(status).to_contain_text(f"iteration {iterations} of {iterations}, loss ")
    expect(page.locator("#training-progress")).to_have_js_property("value", iterations)
    expect(page.locator("[data-testid=training-metrics]")).to_contain_text("angle error")
    badge = page.locator(f"#steps li.step[data-id='{pick['id']}'] [data-testid=training-badge]")
    expect(badge).to_have_text("trained")  # on the step in the list too
    expect(page.locator("[data-testid=training-curve]")).to_be_visible()  # the loss curve
    expect(page.locator("[data-testid=training-clock]")).to_contain_text("elapsed")
    expect(page.locator("#training-cancel")).to_be_hidden()
    expect(note).to_contain_text(f"Heat map of step 2 (pick): run {run['id']}", timeout=30_000)
    lab.wait_until(lambda: loaded(page, "#heatmap"), what="the heat-map overlay")
    legend = page.locator("[data-testid=heatmap-legend]")
    expect(legend).to_be_visible()
    expect(legend).to_contain_text("good grasp")
    expect(legend).to_contain_text("best grasp")
    page.screenshot(path=screenshots / "41-heat-map-and-training.png")
    page.keyboard.press("h")
    expect(page.locator("#heatmap")).to_be_hidden()
    expect(legend).to_be_hidden()
    expect(toggle).to_have_attribute("aria-pressed", "false")

    # Retrain ("t"): a new run (the default config, cancelled here at once) shows up.
    page.keyboard.press("t")
    expect(status).not_to_contain_text(f"Run {run['id']}:")
    newest = lab.ok(lab.api.get(f"/api/training-runs?step_id={pick['id']}&limit=1"))["items"][0]
    assert newest["id"] > run["id"]
    expect(badge).not_to_have_text("trained")
    cancel = page.locator("#training-cancel")
    expect(cancel).to_be_visible()
    cancel.click()  # the page's own Cancel
    expect(status).to_contain_text(f"Run {newest['id']}: cancelled")
    expect(badge).to_have_text("cancelled")
    assert lab.ok(lab.api.get(f"/api/training-runs/{newest['id']}"))["status"] == "cancelled"


def test_z_moves_the_open_demonstrations_object_and_keeps_it_in_view(page, lab, pick_and_place):
    lab.reset()
    lab.open_demo(page, pick_and_place["name"])
    grasp = pick_and_place["steps"][1]["ee_position"]
    others = {o["name"]: o["center"] for o in lab.ok(lab.api.get("/api/scene/objects"))
              if o["name"] != "lego"}
    expect(page.locator("#scene-object")).to_have_value("lego")  # the demonstration's own object
    for _ in range(4):
        before = lab.scene_object("lego")
        page.keyboard.press("z")
        lab.wait_until(lambda: lab.scene_object("lego")["center"] != before["center"],  # noqa: B023 - polled now
                       what="the lego to move")
        x, y, _ = lab.scene_object("lego")["center"]
        assert abs(x - grasp[0]) < 0.05 and abs(y - grasp[1]) < 0.05, "out of the hover pose's view"
    for name, center in others.items():  # the others stay where they were
        assert lab.scene_object(name)["center"] == pytest.approx(center, abs=1e-3), name
    expect(page.locator("#messages")).to_contain_text("in view of the hover pose")
    lab.reset()
