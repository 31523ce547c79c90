"""Demonstration archives through the HTTP API: `GET /api/demonstrations/{id}/export` and
`POST /api/demonstrations/import`."""

from __future__ import annotations

import io
import zipfile

import pytest
from sqlalchemy import select

from server.api.routes import archive as archive_routes
from server.db.database import Database
from server.db.models import Frame


@pytest.fixture
def database(app, client):
    return app.state.database


@pytest.fixture(scope="module")
def camera_png(client):
    """A real wrist-camera frame of the simulated scene."""
    response = client.get("/api/camera/frame", params={"format": "png"})
    assert response.status_code == 200
    return response.content


@pytest.fixture
def demonstration_id(database, build_demonstration, camera_png):
    with database.transaction() as session:
        return build_demonstration(session, extra_png=camera_png).id


@pytest.fixture
def switch_to_fresh_installation(app, client, tmp_path):
    """``switch() -> Database``: point the app at a second, empty database (until the test ends)."""
    original = app.state.database
    opened: list[Database] = []

    def switch() -> Database:
        opened.append(Database.open(f"sqlite:///{tmp_path / 'fresh.db'}"))
        app.state.database = opened[-1]
        return opened[-1]

    try:
        yield switch
    finally:
        app.state.database = original
        for database in opened:
            database.dispose()


def _export(client, demonstration_id) -> bytes:
    response = client.get(f"/api/demonstrations/{demonstration_id}/export")
    assert response.status_code == 200, response.text
    return response.content


def test_export_answers_a_zip_attachment(client, demonstration_id):
    response = client.get(f"/api/demonstrations/{demonstration_id}/export")
    assert response.status_code == 200
    assert response.headers["content-type"] == "application/zip"
    assert response.headers["content-disposition"].startswith(
        'attachment; filename="pick-the-duck.cobot.zip"')
    assert zipfile.ZipFile(io.BytesIO(response.content)).namelist()[0] == "manifest.json"


def test_export_file_name_is_safe_whatever_the_demonstration_is_called(client, database, build_demonstration):
    with database.transaction() as session:
        demonstration_id = build_demonstration(session, name='../Greifen "Ente" / Kiste ✓').id
    disposition = client.get(f"/api/demonstrations/{demonstration_id}/export").headers["content-disposition"]
    assert disposition.startswith('attachment; filename="Greifen-Ente-Kiste.cobot.zip"; ')
    assert "filename*=UTF-8''Greifen%20Ente%20Kiste%20%E2%9C%93.cobot.zip" in disposition


def test_export_of_an_unknown_demonstration_is_404(client):
    response = client.get("/api/demonstrations/987654/export")
    assert response.status_code == 404
    assert response.json()["detail"] == "no demonstration with id 987654"


def test_import_into_a_fresh_installation_gives_the_same_demonstration(
        client, database, demonstration_id, switch_to_fresh_installation, demonstration_snapshot, camera_png):
    data = _export(client, demonstration_id)
    fresh_installation = switch_to_fresh_installation()
    response = client.post("/api/demonstrations/import", content=data,
                           headers={"Content-Type": "application/zip"})
    assert response.status_code == 201, response.text
    body = response.json()
    assert body == {"id": body["id"], "name": "pick the duck", "step_count": 4}
    assert response.headers["location"] == f"/api/demonstrations/{body['id']}"
    with database.transaction() as session:
        original = demonstration_snapshot(session, demonstration_id)
    with fresh_installation.transaction() as session:
        copy = demonstration_snapshot(session, body["id"])
    assert copy == original
    assert copy["steps"][3]["frame"]["png"] == camera_png  # the real camera frame, byte for byte
    assert (copy["steps"][3]["frame"]["width"], copy["steps"][3]["frame"]["height"]) == (640, 480)


def test_reimport_adds_a_copy_and_reuses_the_stored_frames(client, database, demonstration_id, row_counts):
    data = _export(client, demonstration_id)
    with database.transaction() as session:
        before = row_counts(session)
        shas_before = set(session.scalars(select(Frame.sha256)))
    response = client.post("/api/demonstrations/import", content=data,
                           headers={"Content-Type": "application/octet-stream"})
    assert response.status_code == 201, response.text
    assert response.json()["id"] != demonstration_id
    with database.transaction() as session:
        after = row_counts(session)
        assert set(session.scalars(select(Frame.sha256))) == shas_before
    assert after == {**before, "demonstrations": before["demonstrations"] + 1,
                     "steps": before["steps"] + 4, "examples": before["examples"] + 2}


def test_import_accepts_a_multipart_file_upload(client, demonstration_id):
    data = _export(client, demonstration_id)
    response = client.post("/api/demonstrations/import",
                           data={"note": "ignored"},
                           files={"file": ("pick-the-duck.cobot.zip", data, "application/zip")})
    assert response.status_code == 201, response.text
    assert response.json()["step_count"] == 4


def test_multipart_upload_without_a_file_field_is_422(client, row_counts, database):
    with database.transaction() as session:
        before = row_counts(session)
    response = client.post("/api/demonstrations/import",
                           files={"archive": ("x.cobot.zip", b"PK", "application/zip")})
    assert response.status_code == 422
    assert "no complete field 'file'" in response.json()["detail"]
    with database.transaction() as session:
        assert row_counts(session) == before


def test_bad_archive_is_422_and_changes_nothing(client, database, demonstration_id, bad_archive, row_counts):
    make, message = bad_archive
    bad = make(_export(client, demonstration_id))
    with database.transaction() as session:
        before = row_counts(session)
    response = client.post("/api/demonstrations/import", content=bad,
                           headers={"Content-Type": "application/zip"})
    assert response.status_code == 422, response.text
    assert message in response.json()["detail"]
    with database.transaction() as session:
        assert row_counts(session) == before


def test_oversized_upload_is_413_by_its_declared_length(client, monkeypatch, demonstration_id):
    monkeypatch.setattr(archive_routes, "MAX_UPLOAD_BYTES", 1000)
    response = client.post("/api/demonstrations/import", content=_export(client, demonstration_id),
                           headers={"Content-Type": "application/zip"})
    assert response.status_code == 413
    assert "at most 1000" in response.json()["detail"]


def test_oversized_upload_without_a_length_is_413_while_it_streams(client, monkeypatch):
    monkeypatch.setattr(archive_routes, "MAX_UPLOAD_BYTES", 1000)
    def chunks():  # no Content-Length: sent chunked
        for _ in range(100):
            yield bytes(400)

    response = client.post("/api/demonstrations/import", content=chunks(),
                           headers={"Content-Type": "application/zip"})
    assert response.status_code == 413
    assert "more than 1000 bytes" in response.json()["detail"]


def test_empty_body_is_422(client):
    response = client.post("/api/demonstrations/import", content=b"",
                           headers={"Content-Type": "application/zip"})
    assert response.status_code == 422
    assert "not a ZIP archive" in response.json()["detail"]


@pytest.mark.parametrize("body", [{"name": "line\x01feed"}, {"name": "two\nlines"}, {"name": "del\x7f"},
                                  {"name": "ok", "description": "bell \x07"}, {"name": "c1\x85c1"}])
def test_control_characters_in_names_and_descriptions_are_422(client, body):
    """An archive could not carry them back (its import refused them): refused on the way in."""
    response = client.post("/api/demonstrations", json=body)
    assert response.status_code == 422, response.text
    assert "control characters" in response.json()["detail"]
    demo = client.post("/api/demonstrations", json={"name": "renamed later"}).json()
    assert client.patch(f"/api/demonstrations/{demo['id']}", json=body).status_code == 422
    duplicate = client.post(f"/api/demonstrations/{demo['id']}/duplicate", json={"name": body["name"]})
    assert duplicate.status_code == (422 if "description" not in body else 201)


def test_a_description_with_tabs_and_line_breaks_round_trips_through_an_archive(client):
    text = "first line\n\tindented\r\nlast"
    demo = client.post("/api/demonstrations", json={"name": "multi-line", "description": text})
    assert demo.status_code == 201, demo.text
    imported = client.post("/api/demonstrations/import", content=_export(client, demo.json()["id"]),
                           headers={"Content-Type": "application/zip"})
    assert imported.status_code == 201, imported.text
    copy = client.get(f"/api/demonstrations/{imported.json()['id']}").json()
    assert copy["description"] == text and copy["name"] == "multi-line"
