"""Exposing the server on a network (server/api/security.py): the API token on HTTP and the
events WebSocket, CORS closed unless configured, cross-site requests and foreign Host names
refused, request body limits."""

from __future__ import annotations

import json
import logging

import pytest
from starlette.websockets import WebSocketDisconnect

from server.api import security
from server.api.routes import archive as archive_routes

TOKEN = "factory-floor-7f3a"
BEARER = {"Authorization": f"Bearer {TOKEN}"}
HMI = "http://hmi.local:3000"


@pytest.fixture(scope="module")
def secured(app_factory):
    """A client of an app that requires :data:`TOKEN`."""
    return app_factory(api_token=TOKEN)[1]


# -- API token -----------------------------------------------------------------------------------


def test_without_a_token_the_api_answers_401_saying_what_to_send(secured):
    response = secured.get("/api/robot/state")
    assert response.status_code == 401
    detail = response.json()["detail"]
    assert "Authorization: Bearer <token>" in detail and "access_token=<token>" in detail
    assert response.headers["www-authenticate"] == 'Bearer realm="cobot"'


def test_a_wrong_token_is_401_invalid_token(secured):
    for headers, params in (({"Authorization": "Bearer nope"}, {}), ({}, {"access_token": TOKEN[:-1]}),
                            ({"Authorization": f"Bearer {TOKEN}x"}, {})):
        response = secured.get("/api/robot/state", headers=headers, params=params)
        assert response.status_code == 401, (headers, params)
        assert "token is wrong" in response.json()["detail"]
        assert 'error="invalid_token"' in response.headers["www-authenticate"]


def test_an_authorization_header_of_another_scheme_is_401(secured):
    response = secured.get("/api/robot/state", headers={"Authorization": f"Basic {TOKEN}"})
    assert response.status_code == 401
    assert "must be 'Bearer <token>'" in response.json()["detail"]


def test_the_token_as_a_bearer_header_or_access_token_parameter_passes(secured):
    assert secured.get("/api/robot/state", headers=BEARER).status_code == 200
    assert secured.get("/api/robot/state", headers={"Authorization": f"bearer {TOKEN}"}).status_code == 200
    assert secured.get("/api/robot/state", params={"access_token": TOKEN}).status_code == 200
    created = secured.post("/api/demonstrations", json={"name": "with token"}, headers=BEARER)
    assert created.status_code == 201, created.text


def test_images_load_with_the_access_token_parameter(secured):
    assert secured.get("/api/camera/frame").status_code == 401
    frame = secured.get("/api/camera/frame", params={"access_token": TOKEN})
    assert frame.status_code == 200 and frame.headers["content-type"] == "image/jpeg"
    assert secured.get("/api/camera/stream").status_code == 401  # refused, not streamed
    with secured.stream("GET", "/api/camera/stream", params={"access_token": TOKEN}) as stream:
        assert stream.status_code == 200
        assert stream.headers["content-type"].startswith("multipart/x-mixed-replace")


def test_unknown_api_paths_need_the_token_too(secured):
    assert secured.get("/api/no-such-thing").status_code == 401
    assert secured.get("/api/no-such-thing", headers=BEARER).status_code == 404


def test_health_the_page_and_the_docs_stay_open(secured):
    assert secured.get("/api/health").status_code == 200
    page = secured.get("/")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    assert secured.get("/style.css").status_code == 200
    schema = secured.get("/openapi.json").json()
    assert schema["components"]["securitySchemes"]["bearer"]["scheme"] == "bearer"
    assert schema["components"]["securitySchemes"]["access_token"]["in"] == "query"
    assert schema["paths"]["/api/health"]["get"]["security"] == []


def test_the_events_websocket_is_closed_with_4401_without_the_token(secured):
    """The reason says, as a 401 does, whether the token was missing or wrong (the page shows it
    in its token dialog, whichever request was refused first)."""
    for url, says in (("/api/events", "requires its API token"),
                      ("/api/events?access_token=wrong", "is wrong")):
        with secured.websocket_connect(url) as ws:
            with pytest.raises(WebSocketDisconnect) as closed:
                ws.receive_json()
        assert closed.value.code == 4401 and "access_token" in closed.value.reason
        assert says in closed.value.reason and len(closed.value.reason.encode()) <= 123


def test_the_events_websocket_streams_with_the_token(secured):
    with secured.websocket_connect(f"/api/events?access_token={TOKEN}") as ws:
        assert ws.receive_json()["type"] == "robot_state"
    with secured.websocket_connect("/api/events", headers=BEARER) as ws:
        assert ws.receive_json()["type"] == "robot_state"


def test_without_a_configured_token_nothing_changes(client):
    assert client.get("/api/robot/state").status_code == 200
    with client.websocket_connect("/api/events") as ws:
        assert ws.receive_json()["type"] == "robot_state"
    assert "securitySchemes" not in client.get("/openapi.json").json().get("components", {})


@pytest.mark.parametrize("logger, fmt, args", [
    ("uvicorn.access", '%s - "%s %s HTTP/%s" %d',
     ("10.0.0.9:5123", "GET", f"/api/camera/stream?x=1&access_token={TOKEN}&y=2", "1.1", 200)),
    ("uvicorn.error", '%s - "WebSocket %s" [accepted]',
     ("10.0.0.9:5123", f"/api/events?access_token={TOKEN}")),
])
def test_access_tokens_are_blanked_in_uvicorn_log_lines(secured, logger, fmt, args):
    record = logging.LogRecord(logger, logging.INFO, __file__, 1, fmt, args, None)
    assert all(f.filter(record) for f in logging.getLogger(logger).filters)
    assert TOKEN not in record.getMessage() and "access_token=***" in record.getMessage()


@pytest.mark.parametrize("logger, fmt, args, shown", [
    ("uvicorn.access", '%s - "%s %s HTTP/%s" %d',
     ("10.0.0.9:5123", "GET", f"/api/robot/state?access%5Ftoken={TOKEN}", "1.1", 200), "access%5Ftoken=***"),
    ("uvicorn.error", "< GET %s HTTP/1.1", (f"/api/events?x=1&%61ccess_token={TOKEN}",),
     "%61ccess_token=***"),
    ("uvicorn.error", "< %s: %s", ("Authorization", f"Bearer {TOKEN}"), "Authorization: ***"),
    ("uvicorn.error", "< %s: %s", ("authorization", TOKEN), "authorization: ***"),
])
def test_encoded_parameter_names_and_websocket_authorization_headers_are_blanked(secured, logger, fmt,
                                                                                  args, shown):
    record = logging.LogRecord(logger, logging.DEBUG, __file__, 1, fmt, args, None)
    assert all(f.filter(record) for f in logging.getLogger(logger).filters)
    assert TOKEN not in record.getMessage() and shown in record.getMessage()


def test_a_debug_log_of_a_real_server_shows_no_token(tmp_path):
    """``cobot serve --log-level debug``: the encoded parameter is accepted, and neither it nor
    a WebSocket's Authorization header reaches the log."""
    import httpx
    from websockets.sync.client import connect

    from server.process import ServerProcess

    with ServerProcess(tmp_path / "data", {"COBOT_AUTO_TRAIN": "false", "COBOT_REALTIME": "false",
                                           "COBOT_API_TOKEN": TOKEN}, log_level="debug") as server:
        url = f"{server.url}/api/robot/state?access%5Ftoken={TOKEN}"
        assert httpx.get(url, timeout=30).status_code == 200  # accepted: so it must be blanked
        ws_url = server.url.replace("http", "ws") + "/api/events"
        # a copy: Starlette's test client adds its handshake headers to the dict it is given
        for url, headers in ((ws_url, {"Authorization": f"Bearer {TOKEN}"}),
                             (f"{ws_url}?access%5Ftoken={TOKEN}", {})):
            with connect(url, additional_headers=headers, open_timeout=30) as ws:
                assert json.loads(ws.recv(timeout=30))["type"] == "robot_state"
    log = server.log()
    assert "access%5Ftoken=***" in log and "authorization: ***" in log.lower()  # the lines are there
    assert TOKEN not in log


# -- CORS ----------------------------------------------------------------------------------------


def test_cors_is_closed_by_default(client):
    response = client.get("/api/health", headers={"Origin": "http://evil.example"})
    assert response.status_code == 200 and "access-control-allow-origin" not in response.headers
    preflight = client.options("/api/demonstrations", headers={
        "Origin": "http://evil.example", "Access-Control-Request-Method": "POST"})
    assert "access-control-allow-origin" not in preflight.headers


@pytest.fixture(scope="module")
def cors_client(app_factory):
    """A client of an app with a token that lets :data:`HMI`'s pages call it."""
    return app_factory(api_token=TOKEN, cors_origins=[HMI])[1]


def test_configured_origins_may_call_the_api_and_no_others(cors_client):
    allowed = cors_client.get("/api/robot/state", headers={"Origin": HMI, **BEARER})
    assert allowed.status_code == 200 and allowed.headers["access-control-allow-origin"] == HMI
    other = cors_client.get("/api/robot/state", headers={"Origin": "http://evil.example", **BEARER})
    assert "access-control-allow-origin" not in other.headers


def test_a_preflight_from_a_configured_origin_needs_no_token(cors_client):
    preflight = cors_client.options("/api/demonstrations", headers={
        "Origin": HMI, "Access-Control-Request-Method": "POST",
        "Access-Control-Request-Headers": "authorization, content-type"})
    assert preflight.status_code == 200
    assert preflight.headers["access-control-allow-origin"] == HMI
    assert "authorization" in preflight.headers["access-control-allow-headers"].lower()
    refused = cors_client.options("/api/demonstrations", headers={
        "Origin": "http://evil.example", "Access-Control-Request-Method": "POST"})
    assert refused.status_code == 400 and "access-control-allow-origin" not in refused.headers


def test_a_configured_origin_can_read_a_401(cors_client):
    response = cors_client.get("/api/robot/state", headers={"Origin": HMI})
    assert response.status_code == 401 and response.headers["access-control-allow-origin"] == HMI


# -- cross-site requests -------------------------------------------------------------------------

EVIL = "http://evil.example"
OWN = "http://testserver"  # the TestClient's page origin (its Host is "testserver")


def test_cross_site_simple_posts_are_refused_and_change_nothing(client, service):
    """What another site's page can send without a CORS preflight: text/plain, a form, or no body."""
    service.estop()
    try:
        for headers, body in (({"Origin": EVIL, "Content-Type": "text/plain"}, b"{}"),
                              ({"Origin": EVIL, "Content-Type": "application/x-www-form-urlencoded"}, b"a=1"),
                              ({"Origin": EVIL}, b""), ({"Origin": "null"}, b""),
                              ({"Sec-Fetch-Site": "cross-site"}, b"")):
            for path in ("/api/robot/estop/clear", "/api/robot/home", "/api/scene/reset",
                         "/api/demonstrations", "/api/demonstrations/import"):
                response = client.post(path, content=body, headers=headers)
                assert response.status_code == 403, (path, headers, response.text)
                assert "COBOT_CORS_ORIGINS" in response.json()["detail"]
        assert service.estop_engaged  # still
        # a JSON body does not help another origin either (the browser would preflight it)
        refused = client.post("/api/robot/estop/clear", json={}, headers={"Origin": EVIL})
        assert refused.status_code == 403 and service.estop_engaged
        # the page itself: its origin, JSON
        cleared = client.post("/api/robot/estop/clear", json={}, headers={"Origin": OWN})
        assert cleared.status_code == 200, cleared.text
        assert not service.estop_engaged
    finally:
        service.clear_estop()


def test_state_changing_requests_must_say_json(client):
    """A body must be JSON (the import: the archive's types), from anyone; the page's requests
    say JSON even without a body. A script's POST without a body (and no Origin) still works."""
    response = client.post("/api/demonstrations", content=b'{"name": "plain"}',
                           headers={"Content-Type": "text/plain"})
    assert response.status_code == 415 and "application/json" in response.json()["detail"]
    assert client.post("/api/demonstrations", content=b'{"name": "none"}').status_code == 415
    page = client.post("/api/robot/stop", headers={"Origin": OWN})  # a browser, no content type
    assert page.status_code == 415 and "even without a body" in page.json()["detail"]
    assert client.post("/api/robot/stop", headers={"Origin": OWN,
                                                   "Content-Type": "application/json"}).status_code == 200
    assert client.post("/api/robot/stop").status_code == 200  # curl -X POST
    archive = client.post("/api/demonstrations/import", content=b"not a zip",
                          headers={"Content-Type": "application/zip", "Origin": OWN})
    assert archive.status_code == 422  # past the check: not a ZIP archive
    wrong = client.post("/api/demonstrations/import", content=b"x", headers={"Content-Type": "text/plain"})
    assert wrong.status_code == 415 and "application/zip" in wrong.json()["detail"]


def test_reads_from_other_origins_still_pass_without_cors_headers(client):
    response = client.get("/api/robot/state", headers={"Origin": EVIL})
    assert response.status_code == 200 and "access-control-allow-origin" not in response.headers


def test_a_host_header_not_the_servers_is_refused(app_factory):
    """DNS rebinding: evil.example resolved to 127.0.0.1 sends "Host: evil.example"."""
    from server.core.config import Settings

    _, strict = app_factory(allowed_hosts=[])  # the default: the serve host and loopback names
    assert Settings(allowed_hosts=[], host="127.0.0.1").host_names == ["127.0.0.1", "localhost", "::1"]
    for host in ("evil.example", "evil.example:8000", "testserver"):
        response = strict.get("/api/robot/state", headers={"Host": host})
        assert response.status_code == 400, host
        assert "COBOT_ALLOWED_HOSTS" in response.json()["detail"]
    assert strict.get("/", headers={"Host": "evil.example"}).status_code == 400  # the page too
    for host in ("127.0.0.1:8000", "localhost:8000", "[::1]:8000", "LOCALHOST"):
        assert strict.get("/api/robot/state", headers={"Host": host}).status_code == 200, host
    with strict.websocket_connect("/api/events", headers={"Host": "evil.example"}) as ws:
        with pytest.raises(WebSocketDisconnect) as closed:
            ws.receive_json()
    assert closed.value.code == security.WEBSOCKET_BAD_HOST
    assert Settings(allowed_hosts=[], host="0.0.0.0").host_names == ["*"]  # the token is required there
    assert Settings(allowed_hosts="cobot.lab, *.plant").host_names == ["cobot.lab", "*.plant"]
    assert security.host_allowed("arm3.plant", ["*.plant"])
    assert not security.host_allowed("plant", ["*.plant"])
    with pytest.raises(ValueError, match="not a host name"):
        Settings(allowed_hosts=["http://cobot.lab"])


def test_the_events_websocket_refuses_other_sites_pages(client, cors_client):
    with client.websocket_connect("/api/events", headers={"Origin": EVIL}) as ws:
        with pytest.raises(WebSocketDisconnect) as closed:
            ws.receive_json()
    assert closed.value.code == security.WEBSOCKET_FORBIDDEN_ORIGIN
    assert "COBOT_CORS_ORIGINS" in closed.value.reason
    with client.websocket_connect("/api/events", headers={"Origin": OWN}) as ws:
        assert ws.receive_json()["type"] == "robot_state"
    with cors_client.websocket_connect(f"/api/events?access_token={TOKEN}", headers={"Origin": HMI}) as ws:
        assert ws.receive_json()["type"] == "robot_state"


def test_a_configured_origin_may_change_things_with_the_token(cors_client):
    created = cors_client.post("/api/demonstrations", json={"name": "from the HMI"},
                               headers={"Origin": HMI, **BEARER})
    assert created.status_code == 201, created.text
    assert created.headers["access-control-allow-origin"] == HMI
    refused = cors_client.post("/api/demonstrations", json={"name": "evil"},
                               headers={"Origin": EVIL, **BEARER})
    assert refused.status_code == 403


def test_cross_site_requests_to_a_real_server_are_refused(live_server_factory):
    """Over real HTTP: uvicorn's Host header and a text/plain POST as a browser sends it."""
    import httpx

    server = live_server_factory(COBOT_REALTIME="false", COBOT_ALLOWED_HOSTS="")
    with httpx.Client(base_url=server.url, timeout=30) as client:
        assert client.post("/api/robot/estop").status_code == 200
        simple = client.post("/api/robot/estop/clear", content=b"",
                             headers={"Origin": EVIL, "Content-Type": "text/plain"})
        assert simple.status_code == 403
        assert client.get("/api/robot/state").json()["estop_engaged"] is True
        rebound = client.get("/api/robot/state", headers={"Host": f"evil.example:{server.port}"})
        assert rebound.status_code == 400
        own = client.post("/api/robot/estop/clear", json={},
                          headers={"Origin": f"http://127.0.0.1:{server.port}"})
        assert own.status_code == 200, own.text
        assert client.get("/api/robot/state").json()["estop_engaged"] is False


# -- body limits ---------------------------------------------------------------------------------

LIMIT = 2048


@pytest.fixture(scope="module")
def small_limit(app_factory):
    """A client of an app that takes bodies of at most :data:`LIMIT` bytes."""
    return app_factory(max_body_bytes=LIMIT)[1]


def _demonstration_count(client) -> int:
    return client.get("/api/demonstrations").json()["total"]


def test_a_body_over_the_limit_is_413_by_its_content_length(small_limit):
    before = _demonstration_count(small_limit)
    body = json.dumps({"name": "x", "description": "y" * LIMIT}).encode()
    response = small_limit.post("/api/demonstrations", content=body,
                                headers={"Content-Type": "application/json"})
    assert response.status_code == 413
    detail = response.json()["detail"]
    assert f"is {len(body)} bytes" in detail and f"at most {LIMIT} bytes" in detail
    assert "COBOT_MAX_BODY_BYTES" in detail
    assert _demonstration_count(small_limit) == before


def test_a_chunked_body_over_the_limit_is_413_while_it_streams(small_limit):
    before = _demonstration_count(small_limit)

    def chunks():  # no Content-Length: sent chunked
        yield b'{"name": "streamed", "description": "'
        for _ in range(10):
            yield b"z" * 400
        yield b'"}'

    response = small_limit.post("/api/demonstrations", content=chunks(),
                                headers={"Content-Type": "application/json"})
    assert response.status_code == 413
    assert f"more than {LIMIT} bytes" in response.json()["detail"]
    assert _demonstration_count(small_limit) == before


def test_a_body_within_the_limit_passes(small_limit):
    response = small_limit.post("/api/demonstrations", json={"name": "x", "description": "y" * (LIMIT - 100)})
    assert response.status_code == 201, response.text


def test_the_archive_import_takes_more_than_the_json_limit(small_limit):
    response = small_limit.post("/api/demonstrations/import", content=bytes(4 * LIMIT),
                                headers={"Content-Type": "application/zip"})
    assert response.status_code == 422 and "not a ZIP archive" in response.json()["detail"]
    assert security.large_body_limits()["/api/demonstrations/import"] == archive_routes.MAX_UPLOAD_BYTES


def test_the_default_limit_is_one_mebibyte(client):
    response = client.post("/api/demonstrations", json={"name": "big", "description": "y" * (1024 * 1024)})
    assert response.status_code == 413
    assert "at most 1048576 bytes (1.0 MiB, the server's COBOT_MAX_BODY_BYTES)" in response.json()["detail"]


def test_the_token_is_checked_before_the_body_is_read(secured):
    response = secured.post("/api/demonstrations", content=bytes(2 * 1024 * 1024),
                            headers={"Content-Type": "application/json"})
    assert response.status_code == 401
