"""The page is served at ``/`` next to the API (no browser needed)."""

from __future__ import annotations

import re

from fastapi.testclient import TestClient

from server.api.routes.ui import FRONTEND_DIR


def test_the_page_and_its_modules_are_served_and_the_api_still_answers(tmp_path):
    from server.core.config import Settings
    from server.main import create_app

    app = create_app(Settings(data_dir=tmp_path, realtime=False, auto_train=False))
    client = TestClient(app)  # no lifespan: the static files need no robot
    page = client.get("/")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    assert "E-STOP" in page.text and 'id="camera"' in page.text
    modules = sorted(f"js/{path.name}" for path in (FRONTEND_DIR / "js").glob("*.js"))
    assert "js/app.js" in modules and "js/shortcuts.js" in modules
    for module in modules:
        served = client.get(f"/{module}")
        assert served.status_code == 200, module
        assert re.match(r"(text|application)/javascript", served.headers["content-type"]), module
    assert client.get("/style.css").headers["content-type"].startswith("text/css")
    missing = client.get("/api/nothing-here")
    assert missing.status_code == 404 and "detail" in missing.json()
    assert client.get("/no-such-file.js").status_code == 404


def test_the_page_fetches_nothing_from_the_network():
    for path in FRONTEND_DIR.rglob("*"):
        if path.suffix in (".html", ".css", ".js"):
            assert not re.search(r"(https?:)?//[a-z0-9.-]+\.[a-z]{2,}/", path.read_text()), path
