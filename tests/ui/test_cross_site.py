"""Another web site's page, open in the operator's browser, cannot drive the robot: its "simple"
requests (no CORS preflight: text/plain, a form, no body) to the API are refused, and so are its
WebSockets to ``/api/events`` and to the 3D view's port. The operator's own page keeps working."""

from __future__ import annotations

import http.server
import threading

import httpx
import pytest
import viser

from server.process import free_port

EVIL_PAGE = b"""<!doctype html><title>a page of another site</title>
<iframe name="sink"></iframe>
<form id="form" method="post" enctype="text/plain" target="sink"><input name="a" value="b"></form>
"""

ATTACK = """async ({api, viser, version}) => {
  const sent = [];
  for (const path of ["/api/robot/estop/clear", "/api/robot/home", "/api/scene/reset"]) {
    for (const init of [{headers: {"Content-Type": "text/plain"}, body: "{}"}, {}]) {
      try {
        await fetch(api + path, {method: "POST", mode: "no-cors", ...init});
        sent.push(path);
      } catch (error) { sent.push(String(error)); }
    }
  }
  const form = document.getElementById("form");  // a form POST, as in the oldest attacks
  form.action = api + "/api/robot/estop/clear";
  const loaded = new Promise((resolve) => document.querySelector("iframe").onload = resolve);
  form.submit();
  await Promise.race([loaded, new Promise((resolve) => setTimeout(resolve, 5000))]);
  const closeCode = (url, protocols) => new Promise((resolve) => {
    const socket = new WebSocket(url, protocols);
    socket.onclose = (event) => resolve(event.code);
    setTimeout(() => resolve("still open"), 15000);
  });
  return {sent, events: await closeCode(api.replace("http", "ws") + "/api/events"),
          viser: await closeCode(viser, [`viser-v${version}`])};
}"""


WITH_3D_VIEW = True  # the shared server fixture (conftest.py) starts the 3D view too


@pytest.fixture(scope="module")
def evil_site():
    """Another origin (``localhost`` on a port of its own) serving :data:`EVIL_PAGE`."""
    class Page(http.server.BaseHTTPRequestHandler):
        def do_GET(self):  # noqa: N802 - the name http.server calls
            self.send_response(200)
            self.send_header("Content-Type", "text/html")
            self.end_headers()
            self.wfile.write(EVIL_PAGE)

        def log_message(self, *args):
            pass

    site = http.server.ThreadingHTTPServer(("127.0.0.1", free_port()), Page)
    thread = threading.Thread(target=site.serve_forever, daemon=True)
    thread.start()
    yield f"http://localhost:{site.server_address[1]}/"
    site.shutdown()


def test_another_sites_page_cannot_drive_the_robot(browser, server, api, evil_site):
    viewer = api.get("/api/viewer").json()
    assert viewer["enabled"] and viewer["hand_guiding"]
    assert api.post("/api/robot/estop").status_code == 200
    context = browser.new_context()
    try:
        page = context.new_page()
        page.goto(evil_site)
        outcome = page.evaluate(ATTACK, {"api": server.url, "viser": f"ws://127.0.0.1:{viewer['port']}",
                                         "version": viser.__version__})
    finally:
        context.close()
    assert outcome["sent"] == ["/api/robot/estop/clear", "/api/robot/estop/clear", "/api/robot/home",
                               "/api/robot/home", "/api/scene/reset", "/api/scene/reset"]  # opaque answers
    assert api.get("/api/robot/state").json()["estop_engaged"] is True  # nothing was cleared
    assert outcome["events"] == 4403
    assert outcome["viser"] == 4403
    assert api.post("/api/robot/estop/clear").status_code == 200


def test_the_operators_own_page_still_changes_things(page, server, api):
    """The page's requests say JSON, with or without a body (a DELETE has none)."""
    demo = api.post("/api/demonstrations", json={"name": "deleted from the page"}).json()
    status = page.evaluate("""async (id) => {
        const {del, post} = await import("/js/api.js");
        await post("/api/robot/estop");
        await post("/api/robot/estop/clear");
        await del(`/api/demonstrations/${id}`);
        return "done";
    }""", demo["id"])
    assert status == "done"
    assert api.get(f"/api/demonstrations/{demo['id']}").status_code == 404
    assert httpx.get(f"{server.url}/api/robot/state").json()["estop_engaged"] is False
