"""The 3D view in the page: a frame with the server's viser client (on its own port), shown on
demand, and told which demonstration the page has open."""

from __future__ import annotations

from playwright.sync_api import expect

WITH_3D_VIEW = True  # the shared server fixture (conftest.py) starts the 3D view too


def test_the_page_shows_the_3d_view_and_tells_it_the_open_demonstration(page, api, lab, screenshots):
    status = lab.ok(api.get("/api/viewer"))
    assert status["enabled"] and status["hand_guiding"]
    url = f"http://127.0.0.1:{status['port']}/"
    frame = page.locator("#viewer-frame")
    expect(page.locator("#viewer-note")).to_contain_text("drag the gizmo")
    expect(page.locator("#viewer-link")).to_have_attribute("href", url)
    expect(frame).to_be_hidden()  # nothing renders until the operator asks

    demo = lab.ok(api.post("/api/demonstrations", json={"name": "seen in 3D"}), 201)
    lab.open_demo(page, "seen in 3D")
    lab.wait_until(lambda: lab.ok(api.get("/api/viewer"))["demonstration_id"] == demo["id"], 10,
                   "the 3D view to show the open demonstration")

    page.locator("#viewer-toggle").click()
    expect(frame).to_be_visible()
    assert frame.get_attribute("src") == url
    # the viser client loads in the frame and draws into its canvas
    viser = page.frame_locator("#viewer-frame")
    expect(viser.locator("canvas").first).to_be_visible(timeout=60_000)
    expect(viser.get_by_text("Steps of")).to_contain_text("seen in 3D", timeout=30_000)
    page.screenshot(path=screenshots / "viewer-01-shown.png")

    # software WebGL (no GPU here) keeps the page busy for a while as the client starts
    page.locator("#viewer-toggle").click(timeout=60_000)
    expect(frame).to_be_hidden()
    assert frame.get_attribute("src") is None  # unloaded: nothing renders while hidden
    expect(page.locator("#viewer-toggle")).to_have_text("Show 3D view")
