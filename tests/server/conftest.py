"""Fixtures for the HTTP API tests: one real simulated Panda per test module (stepping as fast as
it can), an app built around it, and a reset to the ready pose and default scene before a test."""

from __future__ import annotations

import contextlib
import warnings
from datetime import UTC

import pytest

from server.core.config import Settings
from server.main import create_app
from sim_backend.sim_panda import SimPanda, SimPandaConfig

with warnings.catch_warnings():  # starlette nags about httpx vs httpx2 at import
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient


@pytest.fixture(scope="module")
def robot():
    sim = SimPanda(SimPandaConfig(realtime=False, scene_preset="default", seed=0))
    sim.connect()
    try:
        yield sim
    finally:
        sim.disconnect()


@pytest.fixture(scope="module")
def lockstep_sim():
    """A simulated Panda of the module's own, empty scene, in lockstep: simulated time passes only
    while the test waits on the robot, so what a test measures in simulated seconds does not
    depend on how busy this machine is."""
    sim = SimPanda(SimPandaConfig(realtime=False, lockstep=True, scene_preset="empty"))
    sim.connect()
    try:
        yield sim
    finally:
        sim.disconnect()


@pytest.fixture(scope="module")
def test_settings(tmp_path_factory) -> Settings:
    """Auto-train is off: recording a pick step here must not start a training (the tests of
    auto-train turn it on for their own app)."""
    return Settings(data_dir=tmp_path_factory.mktemp("cobot-data"), camera_fps=15, realtime=False,
                    scene_preset="default", api_token=None, auto_train=False)


@pytest.fixture(scope="module")
def app(robot, test_settings):
    return create_app(test_settings, robot=robot)


@pytest.fixture(scope="module")
def client(app):
    with TestClient(app) as test_client:
        yield test_client


@pytest.fixture(scope="module")
def app_factory(robot, test_settings, tmp_path_factory, request):
    """``start(database="sqlite", **settings) -> (app, client)``: one more app around the
    module's robot, with a data dir (and, for ``"postgresql"``, a database) of its own and
    ``settings`` over ``test_settings``; all shut down at the end of the module."""
    with contextlib.ExitStack() as stack:
        def start(database: str = "sqlite", **settings):
            data_dir = tmp_path_factory.mktemp("cobot-app")
            if database == "postgresql":
                fresh = request.getfixturevalue("fresh_postgres_database")
                url = stack.enter_context(fresh())
            else:
                url = f"sqlite:///{data_dir / 'cobot.db'}"
            app = create_app(test_settings.model_copy(update={"data_dir": data_dir, "database_url": url,
                                                              **settings}), robot=robot)
            return app, stack.enter_context(TestClient(app))

        yield start


@pytest.fixture
def service(app, client):
    return app.state.robot_service


@pytest.fixture
def ready_robot(robot, service):
    """The robot idle at the ready pose with the gripper open, in the default scene."""
    service.stop()
    robot.open_gripper()
    robot.home()
    robot.reset_scene("default")
    return robot


# -- demonstrations and archives (tests/server/test_archive.py, test_api_archive.py) ---------


def _noise_png(seed: int, width: int = 64, height: int = 48) -> bytes:
    import numpy as np

    from server.services.frames import encode_png

    return encode_png(np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8))


@pytest.fixture(scope="session")
def build_demonstration():
    """``build(session, name=..., extra_png=None) -> Demonstration``: move (hover), pick (with
    two examples), move without a frame, place; four distinct frames, one of them used twice,
    poses with floats that only survive a round trip if nothing rounds them."""
    import math

    from server.db.models import Demonstration, Example, Step
    from server.services.frames import store_png

    def build(session, name: str = "pick the duck", extra_png: bytes | None = None):
        hover, target, bin_frame, example = (_noise_png(seed) for seed in (1, 2, 3, 4))
        frames = [store_png(session, png, 64, 48) for png in (hover, target, bin_frame, example)]
        if extra_png is not None:
            from server.services.frames import decode_png
            rgb = decode_png(extra_png)
            frames[2] = store_png(session, extra_png, rgb.shape[1], rgb.shape[0])
        s = math.sqrt(0.5)
        down = [1.0, 0.0, 0.0, 0.0]
        tilted = [s * 0.9999999999999998, s, 0.0, 1e-17]
        joints = [0.1 + 0.2, -0.785, 1 / 3, -2.356, 1e-9, 1.571, 0.785]
        demonstration = Demonstration(name=name, description="hover, grasp, carry, drop\nsecond line")
        demonstration.steps = [
            Step(position=0, action="move", ee_position=[0.5, 0.1 + 0.2, 0.3], ee_orientation=down,
                 joint_positions=joints, gripper_width=0.08, controller=None, frame=frames[0]),
            Step(position=1, action="pick", ee_position=[0.5, 0.3, 0.0151], ee_orientation=tilted,
                 joint_positions=[q + 0.01 for q in joints], gripper_width=0.0213, controller="smart_grasp",
                 frame=frames[1], examples=[
                     Example(ee_position=[0.51, 0.29, 0.3], ee_orientation=down, joint_positions=joints,
                             frame=frames[3]),
                     Example(ee_position=[0.49, 0.31, 0.3], ee_orientation=tilted, joint_positions=joints,
                             frame=frames[0]),
                 ]),
            Step(position=2, action="move", ee_position=[0.4, -0.4, 0.4], ee_orientation=down,
                 joint_positions=joints, gripper_width=0.0213, controller="cartesian", frame=None),
            Step(position=3, action="place", ee_position=[0.4, -0.4, 0.2], ee_orientation=down,
                 joint_positions=joints, gripper_width=0.08, controller=None, frame=frames[2]),
        ]
        session.add(demonstration)
        session.flush()
        return demonstration

    return build


@pytest.fixture(scope="session")
def demonstration_snapshot():
    """``snapshot(session, id) -> dict``: everything an archive must carry, ids left out."""
    from server.db.models import Demonstration

    def utc(value):
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value

    def frame(f):
        return None if f is None else {"sha256": f.sha256, "png": f.png, "width": f.width, "height": f.height}

    def snapshot(session, demonstration_id: int) -> dict:
        d = session.get(Demonstration, demonstration_id)
        return {"name": d.name, "description": d.description, "steps": [{
            "position": s.position, "action": s.action, "ee_position": s.ee_position,
            "ee_orientation": s.ee_orientation, "joint_positions": s.joint_positions,
            "gripper_width": s.gripper_width, "controller": s.controller, "frame": frame(s.frame),
            "created_at": utc(s.created_at), "updated_at": utc(s.updated_at),
            "examples": [{"ee_position": e.ee_position, "ee_orientation": e.ee_orientation,
                          "joint_positions": e.joint_positions, "frame": frame(e.frame),
                          "created_at": utc(e.created_at)} for e in s.examples],
        } for s in d.steps]}

    return snapshot


@pytest.fixture(scope="session")
def row_counts():
    """``counts(session) -> dict``: rows per dataset table."""
    from sqlalchemy import func, select

    from server.db.models import Demonstration, Example, Frame, Step

    def counts(session) -> dict[str, int]:
        return {model.__tablename__: session.scalar(select(func.count()).select_from(model))
                for model in (Demonstration, Step, Frame, Example)}

    return counts


def _rezip(good: bytes, *, manifest=None, drop=(), replace=None, add=()) -> bytes:
    """``good`` rewritten: ``manifest`` edits the parsed manifest in place (or is raw bytes),
    ``drop`` leaves entries out, ``replace`` swaps their bytes, ``add`` appends
    ``(name or ZipInfo, bytes)``."""
    import io
    import json
    import warnings
    import zipfile

    source = zipfile.ZipFile(io.BytesIO(good))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w") as target, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "Duplicate name"
        for info in source.infolist():
            if info.filename in drop:
                continue
            data = source.read(info)
            if info.filename == "manifest.json" and manifest is not None:
                if isinstance(manifest, bytes):
                    data = manifest
                else:
                    parsed = json.loads(data)
                    manifest(parsed)
                    data = json.dumps(parsed).encode()
            data = (replace or {}).get(info.filename, data)
            target.writestr(info.filename, data, compress_type=info.compress_type)
        for name, data in add:
            target.writestr(name, data, compress_type=zipfile.ZIP_DEFLATED)
    return out.getvalue()


def _frame_shas(good: bytes) -> list[str]:
    import io
    import json
    import zipfile

    return [f["sha256"]
            for f in json.loads(zipfile.ZipFile(io.BytesIO(good)).read("manifest.json"))["frames"]]


def _swap_first_frame(good: bytes, png: bytes) -> bytes:
    """Frame 0 replaced by ``png`` under its own sha256, every reference renamed."""
    import hashlib

    old = _frame_shas(good)[0]
    new = hashlib.sha256(png).hexdigest()

    def rename(m):
        m["frames"][0]["sha256"] = new
        for step in m["steps"]:
            step["frame"] = new if step["frame"] == old else step["frame"]
            for example in step["examples"]:
                example["frame"] = new if example["frame"] == old else example["frame"]

    return _rezip(good, manifest=rename, drop={f"frames/{old}.png"}, add=[(f"frames/{new}.png", png)])


def _patch_declared_size(data: bytes, name: str, size: int) -> bytes:
    """Make the local and central headers of ``name`` claim ``size`` inflated bytes."""
    import io
    import struct
    import zipfile

    archive = zipfile.ZipFile(io.BytesIO(data))
    buffer = bytearray(data)
    struct.pack_into("<L", buffer, archive.getinfo(name).header_offset + 22, size)
    at = archive.start_dir
    while buffer[at:at + 4] == b"PK\x01\x02":
        name_length, extra_length, comment_length = struct.unpack_from("<3H", buffer, at + 28)
        if bytes(buffer[at + 46:at + 46 + name_length]).decode() == name:
            struct.pack_into("<L", buffer, at + 24, size)
        at += 46 + name_length + extra_length + comment_length
    return bytes(buffer)


def _symlink_entry():
    import stat
    import zipfile

    info = zipfile.ZipInfo("frames")
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info, b"/etc"


def _lying_manifest(good: bytes) -> bytes:
    import io
    import zipfile

    real = zipfile.ZipFile(io.BytesIO(good)).read("manifest.json")
    padded = _rezip(good, manifest=real + b" " * (40 * 1024 * 1024))  # valid JSON, 40 MB inflated
    return _patch_declared_size(padded, "manifest.json", len(real) + 10)


def _png_bomb(good: bytes) -> bytes:
    """A real 64x48 PNG whose header claims 30000x30000 pixels (2.7 GB decoded)."""
    import struct
    import zlib

    png = bytearray(_noise_png(7))
    struct.pack_into(">II", png, 16, 30000, 30000)
    struct.pack_into(">I", png, 29, zlib.crc32(bytes(png[12:29])))
    return _swap_first_frame(good, bytes(png))


def _edit(change):
    return lambda good: _rezip(good, manifest=change)


def _set_step(index: int, key: str, value):
    def change(m):
        m["steps"][index][key] = value
    return _edit(change)


def _pick_first(m):
    del m["steps"][0]
    for position, step in enumerate(m["steps"]):
        step["position"] = position


# id: (make a bad archive from a good export, a fragment of the message that must name the problem)
BAD_ARCHIVES = {
    "not-a-zip": (lambda good: b"PK\x03\x04 this is not really a zip file", "not a ZIP archive"),
    "truncated-zip": (lambda good: good[: len(good) // 2], "not a"),
    "corrupt-data": (lambda good: good[:60] + bytes(b ^ 0x5A for b in good[60:80]) + good[80:],
                     "'manifest.json' is corrupt"),
    "path-traversal": (lambda good: _rezip(good, add=[("../../etc/cron.d/evil", b"x")]), "'..' component"),
    "nested-traversal": (lambda good: _rezip(good, add=[("frames/../../evil.png", b"x")]), "'..' component"),
    "absolute-path": (lambda good: _rezip(good, add=[("/etc/passwd", b"x")]), "absolute path"),
    "backslash": (lambda good: _rezip(good, add=[("frames\\..\\evil.png", b"x")]), "backslash"),
    "symlink": (lambda good: _rezip(good, add=[_symlink_entry()]), "symbolic link"),
    "unexpected-entry": (lambda good: _rezip(good, add=[("notes.txt", b"hello")]),
                         "unexpected entry 'notes.txt'"),
    "duplicate-entry": (lambda good: _rezip(good, add=[("manifest.json", b"{}")]), "appears more than once"),
    "too-many-entries": (lambda good: _rezip(good, add=[(f"x{i}", b"") for i in range(2100)]), "entries"),
    "zip-bomb": (lambda good: _rezip(good, add=[("frames/" + "0" * 64 + ".png", bytes(20 * 1024 * 1024))]),
                 "zip bomb"),
    "declared-4gb": (lambda good: _patch_declared_size(good, f"frames/{_frame_shas(good)[0]}.png",
                                                       0xFFFFFFF0),
                     "declares 4294967280 bytes"),
    "lying-header": (_lying_manifest, "'manifest.json' is corrupt"),
    "no-manifest": (lambda good: _rezip(good, drop={"manifest.json"}), "no manifest.json"),
    "manifest-not-json": (lambda good: _rezip(good, manifest=b"{not json"), "Invalid JSON"),
    "bad-png": (lambda good: _swap_first_frame(good, b"GIF89a definitely not a PNG"), "not a PNG image"),
    "truncated-png": (lambda good: _swap_first_frame(good, _noise_png(9)[:200]), "could not be decoded"),
    "png-bomb": (_png_bomb, "30000x30000 pixels is larger than 1920x1080"),
    "sha-mismatch": (lambda good: _rezip(good, replace={f"frames/{_frame_shas(good)[0]}.png": _noise_png(8)}),
                     "its sha256 is"),
    "missing-frame": (lambda good: _rezip(good, drop={f"frames/{_frame_shas(good)[1]}.png"}), "is missing"),
    "extra-frame": (lambda good: _rezip(good, add=[("frames/" + "a" * 64 + ".png", _noise_png(8))]),
                    "is not referenced by the manifest"),
    "frame-size-mismatch": (_edit(lambda m: m["frames"][0].update(width=65)), "the manifest says 65x48"),
    "frame-listed-twice": (_edit(lambda m: m["frames"].append(dict(m["frames"][0]))), "listed twice"),
    "dangling-frame-ref": (_set_step(2, "frame", "b" * 64), "steps.2.frame refers to frame bbbb"),
    "nan": (_edit(lambda m: m["steps"][1]["ee_position"].__setitem__(0, float("nan"))),
            "steps.1.ee_position.0: Input should be a finite number"),
    "infinity": (_set_step(0, "gripper_width", float("inf")), "steps.0.gripper_width"),
    "non-unit-quaternion": (_set_step(0, "ee_orientation", [0.0, 0.0, 0.0, 1.01]),
                            "steps.0.ee_orientation: Value error, "
                            "quaternion (x, y, z, w) must have unit length"),
    "unknown-action": (_set_step(0, "action", "jump"),
                       "steps.0.action: Input should be 'move', 'pick' or 'place'"),
    "pick-first": (_edit(_pick_first), "steps.0 is a pick, but a pick needs a step before it"),
    "six-joints": (_set_step(0, "joint_positions", [0.0, -0.785, 0.0, -2.356, 0.0, 1.571]),
                   "steps.0.joint_positions: List should have at least 7 items"),
    "joint-limit": (_set_step(3, "joint_positions", [0.0, -0.785, 0.0, 0.5, 0.0, 1.571, 0.785]),
                    "joint 4 = 0.5000 rad is outside"),
    "outside-workspace": (_set_step(2, "ee_position", [0.5, 0.0, -0.2]), "z = -0.200 m is outside"),
    "positions-out-of-order": (_set_step(1, "position", 5), "steps.1.position is 5"),
    "string-as-number": (_edit(lambda m: m["steps"][0]["ee_position"].__setitem__(0, "0.5")),
                         "steps.0.ee_position.0"),
    "unknown-field": (_set_step(0, "speed", 1.0), "steps.0.speed: Extra inputs are not permitted"),
    "wrong-version": (_edit(lambda m: m.update(version=2)), "format version 2 is not supported"),
    "wrong-format": (_edit(lambda m: m.update(format="other")), "format must be 'cobot-demonstration'"),
    "nul-in-name": (_edit(lambda m: m["demonstration"].update(name="duck\u0000")), "control character"),
    "name-too-long": (_edit(lambda m: m["demonstration"].update(name="x" * 201)),
                      "demonstration.name: String should have at most 200 characters"),
    "controller-too-long": (_set_step(0, "controller", "c" * 41), "steps.0.controller"),
}


@pytest.fixture(params=sorted(BAD_ARCHIVES))
def bad_archive(request):
    """``(make, message)``: ``make(good_archive_bytes)`` is a bad archive whose refusal must
    mention ``message``."""
    return BAD_ARCHIVES[request.param]
