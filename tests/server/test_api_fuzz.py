"""The HTTP API against its own OpenAPI schema (schemathesis): for generated requests, valid
and invalid, never a 500 and never an answer that breaks the documented response schema.

Requests go through the Starlette test client of an app from tests/server/conftest.py (around a
simulated Panda stepping as fast as it can), which runs the app's lifespan; a third of them use
ids that exist instead of generated ones. Left out: ``/api/camera/stream``, which streams until
the client goes, and the events WebSocket (not in the OpenAPI schema). Motions are started with
``wait=false`` and halted after each request, so that a generated ``speed`` of 1e-300 costs no
more than any other.
"""

from __future__ import annotations

import pytest
import requests
import schemathesis
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import response_schema_conformance

from server.core.config import Settings
from server.main import create_app
from server.services import training_runs as runs

MAX_EXAMPLES = 15
"""Generated requests per operation (about 50 operations): keeps the test near a minute."""

MOVES_THE_ROBOT = {"/api/robot/jog", "/api/robot/move/joints", "/api/robot/move/pose",
                   "/api/robot/home", "/api/robot/gripper"}


@pytest.fixture(scope="module")
def fuzzed_app(app_factory):
    """An app of its own; training runs are only queued (nothing trains in the background)."""
    return app_factory(embedded_worker=False)


@pytest.fixture(scope="module")
def known_ids(fuzzed_app, pick_demonstration):
    """``ids(step, training, disposable) -> {path parameter: value}``: ids that exist, so that
    requests also reach past the 404 of an unknown id. A demonstration with a hover step and a
    pick step trained with ``training`` (a config), made again if a request deleted either step;
    ``disposable``: a demonstration made for this request alone (for a DELETE)."""
    app, client = fuzzed_app
    seeded: dict = {}

    def make(training: dict | None) -> dict:
        demonstration, move, pick = pick_demonstration(app.state.database, name="fuzzed")
        frame_id = client.get(f"/api/demonstrations/{demonstration}/steps/{move}").json()["frame_id"]
        made = {"demonstration_id": demonstration, "move": move, "pick": pick, "frame_id": frame_id}
        if training is not None:
            with app.state.database.session() as session:
                made["run_id"] = runs.create_run(session, pick, training).id
            assert runs.execute_run(app.state.database.url, made["run_id"], "fuzz") == "succeeded"
        return made

    def intact() -> bool:
        return all(client.get(f"/api/demonstrations/{seeded['demonstration_id']}/steps/{seeded[step]}")
                   .status_code == 200 for step in ("move", "pick"))

    def ids(step: str, training: dict, disposable: bool) -> dict:
        if disposable:
            known = make(None)
        else:
            if not seeded or not intact():
                seeded.update(make(training))
            known = seeded
        objects = client.get("/api/scene/objects").json()
        return {"demonstration_id": known["demonstration_id"], "step_id": known[step],
                "frame_id": known["frame_id"], "run_id": known.get("run_id", 1),
                **({"name": objects[0]["name"]} if objects else {})}

    return ids


def _openapi() -> dict:
    """The app's OpenAPI schema, at collection (creating an app connects and opens nothing).
    Not ``schemathesis.pytest.from_fixture``: it does not run under pytest 9."""
    return create_app(Settings(api_token=None, realtime=False)).openapi()


schema = schemathesis.openapi.from_dict(_openapi()).exclude(path="/api/camera/stream")
schemathesis.serializer.alias("application/zip", "application/octet-stream")  # the archive import


def _send(client, case):
    """``case`` through the test client: the request as schemathesis would send it (requests
    encodes it, multipart bodies included), its bytes handed to httpx."""
    request = requests.Request(**case.as_transport_kwargs(base_url=str(client.base_url))).prepare()
    body = request.body.encode() if isinstance(request.body, str) else request.body
    return client.request(request.method, request.url, content=body, headers=dict(request.headers))


@schema.parametrize()
@schema.given(target=st.sampled_from(["generated", "move", "pick"]))
@settings(max_examples=MAX_EXAMPLES, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much,
                                 HealthCheck.function_scoped_fixture])
def test_the_api_answers_any_request_without_a_server_error(case, target, fuzzed_app, known_ids,
                                                             tiny_training):
    """``target``: the path's ids as generated, or those of the stored move or pick step."""
    _, client = fuzzed_app
    if target != "generated" and case.path_parameters:
        known = known_ids(target, tiny_training, disposable=case.method == "DELETE")
        case.path_parameters = {name: known.get(name, value) for name, value in case.path_parameters.items()}
    moves = case.path in MOVES_THE_ROBOT or case.path.endswith("/replay")
    if moves:
        case.query = {**(case.query or {}), "wait": "false"}
        if isinstance(case.body, dict) and "wait" in case.body:
            case.body["wait"] = False
    try:
        response = _send(client, case)
        case.validate_response(response, checks=[not_a_server_error, response_schema_conformance])
    finally:
        if moves or case.path.startswith("/api/robot/estop"):
            client.post("/api/robot/estop")  # halts motions and replays alike
            client.post("/api/robot/estop/clear")
