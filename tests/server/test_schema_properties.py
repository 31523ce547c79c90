"""Property tests (hypothesis) of what the API accepts: poses and quaternions, request bodies and
training configs. Whatever comes in is either accepted in a consistent form or refused with a
``pydantic.ValidationError`` (a 422 naming the field), never another exception."""

from __future__ import annotations

import ast
import json
import math
import types
import typing
from pathlib import Path

import numpy as np
import pytest
from annotated_types import Ge, Gt, Le, Lt
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel, ValidationError

from server.api.schemas import (
    archive,
    camera,
    common,
    controllers,
    demonstrations,
    health,
    learning,
    replays,
    robot,
    scene,
    training,
    viewer,
)
from server.geometry import QUATERNION_TOLERANCE, quaternion_multiply, roll_pitch_yaw, rotation_matrix
from workers.dataset import CROP, SampleConfig
from workers.training import TrainingConfig

ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)
FINITE = st.floats(allow_nan=False, allow_infinity=False)
QUATERNIONS = st.lists(ANY_FLOAT, min_size=4, max_size=4)
JSON_LIKE = st.recursive(
    st.none() | st.booleans() | st.integers() | ANY_FLOAT | st.text(max_size=20),
    lambda children: (st.lists(children, max_size=8)
                      | st.dictionaries(st.text(max_size=10), children, max_size=5)),
    max_leaves=20)
"""What a JSON body can carry (NaN and infinity too: Python's json parses them)."""

SCHEMA_MODULES = (archive, camera, common, controllers, demonstrations, health, learning, replays, robot,
                  scene, training, viewer)
REQUEST_MODELS = sorted(
    {model for module in SCHEMA_MODULES for model in vars(module).values()
     if isinstance(model, type) and issubclass(model, BaseModel) and model.__module__ == module.__name__
     and model.model_config.get("extra") == "forbid" and model.model_fields},
    key=lambda model: model.__name__)
"""Every request body of the API (they forbid unknown fields; responses do not)."""


def _direction(v) -> np.ndarray:
    v = np.asarray(v, float) / np.max(np.abs(v))  # first to about 1: squares of 1e300 overflow
    return v / np.linalg.norm(v)


def _parallel(a, b) -> bool:
    return np.allclose(_direction(a), _direction(b), atol=1e-12)


# -- quaternions ---------------------------------------------------------------------------------


@pytest.mark.parametrize("model, fields", [(robot.MovePoseRequest, {"position": [0.5, 0.0, 0.3]}),
                                           (scene.ObjectPoseRequest, {"position": [0.5, 0.0]})])
@given(orientation=QUATERNIONS)
def test_a_pose_quaternion_is_refused_or_scaled_to_unit_length(model, fields, orientation):
    norm = math.hypot(*orientation) if all(map(math.isfinite, orientation)) else math.nan
    try:
        accepted = model(**fields, orientation=orientation).orientation
    except ValidationError as error:
        assert not norm >= 1e-6, f"{orientation} (norm {norm}) is a usable quaternion"
        assert all(e["loc"][0] == "orientation" for e in error.errors())
        return
    assert norm >= 1e-6
    assert math.hypot(*accepted) == pytest.approx(1.0, abs=1e-12)
    assert _parallel(accepted, orientation)


@given(orientation=QUATERNIONS)
def test_a_step_quaternion_must_be_unit_within_the_tolerance_and_is_normalized(orientation):
    finite = all(map(math.isfinite, orientation))
    try:
        accepted = demonstrations.StepUpdate(ee_orientation=orientation).ee_orientation
    except ValidationError as error:
        assert not (finite and abs(math.hypot(*orientation) - 1.0) <= QUATERNION_TOLERANCE)
        assert all(e["loc"][0] == "ee_orientation" for e in error.errors())
        if finite:
            assert "unit quaternion" in str(error)
        return
    assert finite and abs(math.hypot(*orientation) - 1.0) <= QUATERNION_TOLERANCE
    assert math.hypot(*accepted) == pytest.approx(1.0, abs=1e-12)
    assert _parallel(accepted, orientation)


@given(q=st.lists(FINITE, min_size=4, max_size=4).filter(lambda q: math.hypot(*q) > 1e-6))
def test_any_nonzero_quaternion_is_a_rotation_that_roll_pitch_yaw_reproduces(q):
    m = rotation_matrix(q)
    assert np.allclose(m @ m.T, np.eye(3), atol=1e-9) and np.linalg.det(m) == pytest.approx(1.0, abs=1e-9)
    roll, pitch, yaw = roll_pitch_yaw(q)
    about_z = (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))
    about_y = (0.0, math.sin(pitch / 2), 0.0, math.cos(pitch / 2))
    about_x = (math.sin(roll / 2), 0.0, 0.0, math.cos(roll / 2))
    rebuilt = quaternion_multiply(about_z, quaternion_multiply(about_y, about_x))
    # Within 1e-5, except within ~1e-3 rad of gimbal lock (pitch at +-90 degrees), where roll and
    # yaw blur into each other and the split between them is good to about cos(pitch).
    near_lock = abs(math.cos(pitch)) < 1e-3
    assert np.allclose(rotation_matrix(rebuilt), m,
                       atol=1e-5 + (2 * abs(math.cos(pitch)) if near_lock else 0.0))


# -- request bodies ------------------------------------------------------------------------------


def _bodies(model: type[BaseModel]) -> st.SearchStrategy[dict]:
    """Bodies with the model's field names (and a stray one now and then), any values."""
    names = st.sampled_from([*model.model_fields, "d_x"])
    return st.dictionaries(names, JSON_LIKE, max_size=len(model.model_fields) + 1)


@pytest.mark.parametrize("model", REQUEST_MODELS, ids=lambda model: model.__name__)
@settings(max_examples=150, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_a_request_body_is_refused_naming_a_field_or_round_trips(model, data):
    body = data.draw(_bodies(model))
    try:
        parsed = model.model_validate(body)
    except ValidationError as error:
        for e in error.errors():
            assert e["msg"], e
            assert not e["loc"] or e["loc"][0] in model.model_fields or e["loc"][0] == "d_x", e
        return
    again = model.model_validate_json(parsed.model_dump_json(exclude_unset=True))
    assert again.model_dump() == parsed.model_dump()



def test_every_request_body_has_the_one_strict_base():
    assert REQUEST_MODELS
    for model in REQUEST_MODELS:
        assert issubclass(model, common.RequestModel), model


def test_the_schemas_mirror_the_routes_and_import_nothing_from_the_services():
    schemas_dir = Path(common.__file__).parent
    routes = {path.stem for path in (schemas_dir.parent / "routes").glob("*.py")}
    modules = {path.stem for path in schemas_dir.glob("*.py")} - {"__init__", "common"}
    assert modules <= routes, modules - routes
    assert modules == {module.__name__.rsplit(".", 1)[1] for module in SCHEMA_MODULES} - {"common"}
    for path in schemas_dir.glob("*.py"):
        imported = {node.module for node in ast.walk(ast.parse(path.read_text()))
                    if isinstance(node, ast.ImportFrom) and node.module}
        imported |= {alias.name for node in ast.walk(ast.parse(path.read_text()))
                     if isinstance(node, ast.Import) for alias in node.names}
        assert not {m for m in imported if m.startswith("server.services")}, path.name


# -- training configs ----------------------------------------------------------------------------

# Fields whose validators say more than their bounds.
_OVERRIDES = {
    "channels": st.tuples(*[st.integers(1, 256)] * 4),
    "context_radius": st.tuples(*[st.floats(8.0, CROP / math.sqrt(2))] * 2).map(lambda r: tuple(sorted(r))),
}


def _valid_value(name: str, annotation, metadata) -> st.SearchStrategy:
    if name in _OVERRIDES:
        return _OVERRIDES[name]
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return _valid_config(annotation)
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        (inner,) = [a for a in typing.get_args(annotation) if a is not type(None)]
        return st.none() | _valid_value(name, inner, metadata)
    if typing.get_origin(annotation) is typing.Literal:
        return st.sampled_from(typing.get_args(annotation))
    if annotation is bool:
        return st.booleans()
    low = next((m.ge if isinstance(m, Ge) else m.gt for m in metadata if isinstance(m, (Ge, Gt))), None)
    high = next((m.le if isinstance(m, Le) else m.lt for m in metadata if isinstance(m, (Le, Lt))), None)
    if annotation is int:
        return st.integers(low, high)
    assert annotation is float, f"no strategy for {name}: {annotation}"
    return st.floats(low, high, allow_nan=False, allow_infinity=False,
                     exclude_min=any(isinstance(m, Gt) for m in metadata),
                     exclude_max=any(isinstance(m, Lt) for m in metadata))


def _valid_config(model: type[BaseModel]) -> st.SearchStrategy[dict]:
    """Configs within every documented bound, any subset of the fields given."""
    return st.fixed_dictionaries({}, optional={
        name: _valid_value(name, field.annotation, field.metadata)
        for name, field in model.model_fields.items()})


@settings(max_examples=200)
@given(config=_valid_config(TrainingConfig))
def test_any_config_within_the_documented_bounds_is_accepted_and_round_trips(config):
    parsed = TrainingConfig.model_validate(config)
    stored = json.loads(json.dumps(parsed.model_dump(mode="json")))  # as the run's JSON column keeps it
    assert TrainingConfig.model_validate(stored) == parsed
    assert TrainingConfig.model_validate_json(parsed.model_dump_json()) == parsed


@settings(max_examples=300)
@given(data=st.data())
def test_a_config_with_one_nonsense_field_is_refused_naming_that_field(data):
    config = data.draw(_valid_config(TrainingConfig))
    if data.draw(st.booleans(), label="in samples"):
        target, model, where = config.setdefault("samples", {}), SampleConfig, ("samples",)
    else:
        target, model, where = config, TrainingConfig, ()
    name = data.draw(st.sampled_from([*model.model_fields, "learning_rate"]), label="field")
    target[name] = data.draw(JSON_LIKE, label="value")
    where += (name,)
    try:
        parsed = TrainingConfig.model_validate(config)
    except ValidationError as error:
        for e in error.errors():
            assert tuple(e["loc"][:len(where)]) == where, (where, e)
        return
    assert TrainingConfig.model_validate_json(parsed.model_dump_json()) == parsed


# -- through HTTP --------------------------------------------------------------------------------

JSON = {"Content-Type": "application/json"}


@pytest.fixture(scope="module")
def api(app_factory, pick_demonstration):
    """A client, and a demonstration of a hover step and a pick step; nothing trains."""
    app, client = app_factory(embedded_worker=False)
    return (client, *pick_demonstration(app.state.database))


@settings(max_examples=40, deadline=None)
@given(orientation=QUATERNIONS)
def test_a_step_orientation_is_422_naming_the_field_or_stored_normalized(api, orientation):
    client, demonstration, move, _ = api
    body = json.dumps({"ee_orientation": orientation})  # NaN and Infinity as Python's json writes them
    response = client.patch(f"/api/demonstrations/{demonstration}/steps/{move}", content=body, headers=JSON)
    assert response.status_code in (200, 422), response.text
    if response.status_code == 422:
        assert "ee_orientation" in response.json()["detail"]
        return
    stored = response.json()["ee_orientation"]
    assert math.hypot(*stored) == pytest.approx(1.0, abs=1e-12) and _parallel(stored, orientation)


@settings(max_examples=25, deadline=None)
@given(config=_valid_config(TrainingConfig)
       | st.dictionaries(st.sampled_from([*TrainingConfig.model_fields, "learning_rate"]), JSON_LIKE,
                         max_size=3))
def test_a_training_config_is_422_naming_the_field_or_queued_as_given(api, config):
    client, demonstration, _, pick = api
    body = json.dumps({"config": config})
    response = client.post(f"/api/demonstrations/{demonstration}/steps/{pick}/train", content=body,
                           headers=JSON)
    assert response.status_code in (202, 422), response.text
    if response.status_code == 422:
        assert "body.config." in response.json()["detail"]
        return
    run = response.json()
    assert client.post(f"/api/training-runs/{run['id']}/cancel").status_code == 200
    assert TrainingConfig.model_validate(run["config"]) == TrainingConfig.model_validate(config)
