"""Demonstration archives at the service level, on SQLite and on PostgreSQL: an export imports
into a fresh installation unchanged, and a bad archive is refused whole."""

from __future__ import annotations

import io
import json
import uuid
import zipfile

import pytest
from sqlalchemy import create_engine, select, text
from sqlalchemy.engine import make_url

from server.db.database import Database
from server.db.models import Demonstration, Frame
from server.errors import InvalidRequest, NotFound
from server.services import archive
from server.services.archive import export_demonstration, import_demonstration


@pytest.fixture
def database(database_url):
    db = Database.open(database_url)
    try:
        yield db
    finally:
        db.dispose()


def _new_postgres_database(server_url: str, stack: list) -> str:
    """A new empty database on the PostgreSQL server; ``stack`` remembers it for dropping."""
    url = make_url(server_url)
    name = f"cobot_test_{uuid.uuid4().hex[:12]}"
    admin = create_engine(url, isolation_level="AUTOCOMMIT")
    with admin.connect() as connection:
        connection.execute(text(f'CREATE DATABASE "{name}"'))
    stack.append((admin, name))
    return url.set(database=name).render_as_string(hide_password=False)


@pytest.fixture
def fresh_database(request, database_url, tmp_path):
    """A second, empty installation on the same kind of database."""
    created: list = []
    if database_url.startswith("sqlite"):
        url = f"sqlite:///{tmp_path / 'other.db'}"
    else:
        url = _new_postgres_database(request.getfixturevalue("postgres_server_url"), created)
    db = Database.open(url)
    try:
        yield db
    finally:
        db.dispose()
        for admin, name in created:
            with admin.connect() as connection:
                connection.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
            admin.dispose()


@pytest.fixture
def exported(database, build_demonstration):
    with database.transaction() as session:
        demonstration_id = build_demonstration(session).id
    with database.transaction() as session:
        return demonstration_id, export_demonstration(session, demonstration_id)


def test_export_is_a_zip_with_a_manifest_and_each_frame_once_byte_for_byte(database, exported):
    demonstration_id, data = exported
    entries = zipfile.ZipFile(io.BytesIO(data)).infolist()
    manifest = json.loads(zipfile.ZipFile(io.BytesIO(data)).read("manifest.json"))
    assert manifest["format"] == "cobot-demonstration" and manifest["version"] == 1
    assert manifest["demonstration"]["name"] == "pick the duck"
    assert [s["action"] for s in manifest["steps"]] == ["move", "pick", "move", "place"]
    assert [s["controller"] for s in manifest["steps"]] == [None, "smart_grasp", "cartesian", None]
    assert manifest["steps"][2]["frame"] is None
    assert len(manifest["steps"][1]["examples"]) == 2
    with database.transaction() as session:
        stored = {f.sha256: f.png for f in session.scalars(select(Frame))}
    assert len(manifest["frames"]) == 4  # five uses, four distinct frames
    frame_entries = [e for e in entries if e.filename.startswith("frames/")]
    assert sorted(e.filename for e in frame_entries) == sorted(f"frames/{sha}.png" for sha in stored)
    archive_file = zipfile.ZipFile(io.BytesIO(data))
    for entry in frame_entries:
        assert entry.compress_type == zipfile.ZIP_STORED
        assert archive_file.read(entry) == stored[entry.filename[len("frames/"):-len(".png")]]


def test_round_trip_into_a_fresh_database_keeps_everything(
        database, fresh_database, exported, demonstration_snapshot, row_counts):
    demonstration_id, data = exported
    with fresh_database.transaction() as session:
        imported = import_demonstration(session, data)
        imported_id = imported.id
    with database.transaction() as session:
        original = demonstration_snapshot(session, demonstration_id)
    with fresh_database.transaction() as session:
        copy = demonstration_snapshot(session, imported_id)
        assert row_counts(session) == {"demonstrations": 1, "steps": 4, "frames": 4, "examples": 2}
    assert copy == original
    assert copy["steps"][0]["joint_positions"][0] == 0.1 + 0.2  # not rounded on the way
    assert copy["steps"][0]["frame"]["png"] == original["steps"][0]["frame"]["png"]


def test_export_of_an_import_is_the_same_archive_but_for_its_time(database, fresh_database, exported):
    _, data = exported
    with fresh_database.transaction() as session:
        imported_id = import_demonstration(session, data).id
    with fresh_database.transaction() as session:
        again = export_demonstration(session, imported_id)

    def contents(archive_bytes):
        z = zipfile.ZipFile(io.BytesIO(archive_bytes))
        manifest = json.loads(z.read("manifest.json"))
        del manifest["exported_at"], manifest["demonstration"]["created_at"], \
            manifest["demonstration"]["updated_at"]
        return manifest, {name: z.read(name) for name in z.namelist() if name != "manifest.json"}

    assert contents(again) == contents(data)


def test_reimport_into_the_same_database_reuses_its_frames(database, exported, row_counts):
    demonstration_id, data = exported
    with database.transaction() as session:
        before = row_counts(session)
        imported = import_demonstration(session, data)
        step_ids = [s.id for s in imported.steps]
        assert imported.id != demonstration_id and imported.name == "pick the duck"
    with database.transaction() as session:
        after = row_counts(session)
        original_steps = session.get(Demonstration, demonstration_id).steps
        assert not set(step_ids) & {s.id for s in original_steps}
        assert [s.frame_id for s in session.get(Demonstration, imported.id).steps] == \
            [s.frame_id for s in original_steps]
    assert after == {"demonstrations": before["demonstrations"] + 1, "steps": before["steps"] + 4,
                     "frames": before["frames"], "examples": before["examples"] + 2}


def test_export_of_an_unknown_demonstration_is_not_found(database):
    with database.transaction() as session, pytest.raises(NotFound, match="no demonstration with id 999"):
        export_demonstration(session, 999)


def test_empty_demonstration_round_trips(database):
    with database.transaction() as session:
        session.add(empty := Demonstration(name="nothing yet", description=""))
        session.flush()
        data = export_demonstration(session, empty.id)
        copy = import_demonstration(session, data)
        assert (copy.name, copy.steps) == ("nothing yet", [])


def test_a_failure_while_writing_leaves_no_partial_demonstration_or_orphan_frame(
        database, exported, row_counts, monkeypatch):
    _, data = exported
    with database.transaction() as session:
        session.execute(text("DELETE FROM demonstrations"))
        session.execute(text("DELETE FROM frames"))
    real_store = archive.frame_store.store_png
    calls = []

    def failing_store(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise RuntimeError("disk full")
        return real_store(*args, **kwargs)

    monkeypatch.setattr(archive.frame_store, "store_png", failing_store)
    with pytest.raises(RuntimeError, match="disk full"):
        with database.transaction() as session:
            import_demonstration(session, data)
    with database.transaction() as session:
        assert row_counts(session) == {"demonstrations": 0, "steps": 0, "frames": 0, "examples": 0}


def test_total_inflated_size_is_bounded(database, exported, monkeypatch):
    _, data = exported
    monkeypatch.setattr(archive, "MAX_TOTAL_BYTES", 10_000)
    with pytest.raises(InvalidRequest, match="declare .* bytes in all; at most 10000"):
        archive.read_archive(data)


def test_oversized_archive_is_refused_before_it_is_opened(monkeypatch):
    monkeypatch.setattr(archive, "MAX_ARCHIVE_BYTES", 100)
    with pytest.raises(InvalidRequest, match="the archive is 101 bytes; at most 100"):
        archive.read_archive(b"PK" + bytes(99))


# One database per backend for all the bad archives: a refusal must not change it.
@pytest.fixture(scope="module", params=["sqlite", "postgresql"])
def loaded_database(request, tmp_path_factory):
    created: list = []
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path_factory.mktemp('archive') / 'cobot.db'}"
    else:
        url = _new_postgres_database(request.getfixturevalue("postgres_server_url"), created)
    db = Database.open(url)
    build = request.getfixturevalue("build_demonstration")
    with db.transaction() as session:
        demonstration_id = build(session).id
    with db.transaction() as session:
        good = export_demonstration(session, demonstration_id)
    try:
        yield db, good
    finally:
        db.dispose()
        for admin, name in created:
            with admin.connect() as connection:
                connection.execute(text(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)'))
            admin.dispose()


def test_bad_archive_is_refused_and_writes_nothing(loaded_database, bad_archive, row_counts):
    db, good = loaded_database
    make, message = bad_archive
    bad = make(good)
    with db.transaction() as session:
        before = row_counts(session)
    with db.transaction() as session:  # committed: anything written before the refusal would stay
        with pytest.raises(InvalidRequest) as refused:
            import_demonstration(session, bad)
    assert message in str(refused.value)
    with db.transaction() as session:
        assert row_counts(session) == before


def test_the_good_archive_of_the_bad_archive_tests_imports(loaded_database):
    db, good = loaded_database
    with db.transaction() as session:
        assert len(import_demonstration(session, good).steps) == 4
