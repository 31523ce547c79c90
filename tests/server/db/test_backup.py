"""``cobot db backup``: a consistent copy of the database while demonstrations are being written."""

from __future__ import annotations

import contextlib
import shutil
import subprocess
import threading
import time

import pytest
from sqlalchemy import select
from sqlalchemy.engine import make_url

from server import cli
from server.db.backup import sqlite_integrity_errors
from server.db.database import Database
from server.db.migrate import current_revision, head_revision
from server.db.models import Demonstration, Frame, Step
from server.services import demonstrations as store


class Recorder:
    """Records demonstrations (one move step with a fresh frame each) from a thread, through the
    service layer, until stopped; ``acknowledged`` holds (demonstration id, step id) of each one
    whose transactions have committed."""

    def __init__(self, database: Database, snapshot) -> None:
        self.database, self.snapshot = database, snapshot
        self.acknowledged: list[tuple[int, int]] = []
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="recorder")

    def _run(self) -> None:
        try:
            seed = 0
            while not self._stop.is_set():
                with self.database.session() as session:
                    demonstration = store.create_demonstration(session, f"recorded {seed}")
                    step = store.add_step(session, demonstration.id, "move", self.snapshot(seed))
                self.acknowledged.append((demonstration.id, step.id))
                seed += 1
        except BaseException as exc:  # noqa: BLE001 - the test reports it
            self.error = exc

    def __enter__(self) -> Recorder:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(60)
        assert self.error is None, f"the recorder failed: {self.error!r}"

    def wait_for(self, count: int, timeout: float = 60.0) -> None:
        deadline = time.monotonic() + timeout
        while len(self.acknowledged) < count:
            assert time.monotonic() < deadline and self._thread.is_alive(), self.error
            time.sleep(0.02)


def _libpq(url: str) -> str:
    return make_url(url).set(drivername="postgresql").render_as_string(hide_password=False)


@pytest.fixture
def backup(monkeypatch, capsys):
    """``backup(url, path, *options) -> (exit code, stdout, stderr)``: ``cobot db backup``."""
    def run(url: str, path, *options: str):
        monkeypatch.setenv("COBOT_DATABASE_URL", url)
        code = cli.main(["db", "backup", str(path), *options])
        out, err = capsys.readouterr()
        return code, out, err

    return run


def test_a_backup_taken_while_demonstrations_are_recorded_holds_every_acknowledged_one(
        database_url, tmp_path, backup, pick_demonstration, request):
    cleanup = contextlib.ExitStack()
    request.addfinalizer(cleanup.close)
    postgres = make_url(database_url).get_backend_name() == "postgresql"
    if postgres and shutil.which("pg_dump") is None:
        pytest.skip("pg_dump is not installed")
    database = Database.open(database_url)
    path = tmp_path / "backup.db"
    try:
        with Recorder(database, pick_demonstration.snapshot) as recorder:
            recorder.wait_for(5)
            # A transaction in flight during the backup: it must not wait for it, nor copy half of it.
            with database.session() as in_flight, in_flight.begin():
                in_flight.add(Demonstration(name="in flight"))
                in_flight.flush()
                before = list(recorder.acknowledged)
                code, out, err = backup(database_url, path)
            recorder.wait_for(len(recorder.acknowledged) + 2)  # still recording after the backup
        assert code == 0, err
        assert f"wrote {path}" in out and f"schema revision {head_revision(database_url)}" in out
    finally:
        database.dispose()

    if postgres:  # restore the dump into a database of its own, and look at that
        restored_url = cleanup.enter_context(request.getfixturevalue("fresh_postgres_database")())
        restored = subprocess.run(["pg_restore", "--no-owner", f"--dbname={_libpq(restored_url)}", str(path)],
                                  capture_output=True, text=True)
        assert restored.returncode == 0, restored.stderr
    else:
        assert sqlite_integrity_errors(path) == []
        restored_url = f"sqlite:///{path}"
    copy = Database(restored_url)  # not Database.open: the copy must be at head by itself
    try:
        assert current_revision(copy.engine) == head_revision(restored_url)
        with copy.session() as session:
            steps = {s.id: s for s in session.scalars(select(Step))}
            demonstrations = dict(session.execute(select(Demonstration.id, Demonstration.name)).all())
            frames = set(session.scalars(select(Frame.id)))
        for demonstration_id, step_id in before:
            assert demonstration_id in demonstrations and step_id in steps
            assert steps[step_id].demonstration_id == demonstration_id
        assert all(s.frame_id in frames for s in steps.values())  # no step without its frame
        assert "in flight" not in demonstrations.values()
        assert f"  demonstrations: {len(demonstrations)} rows" in out
        assert f"  steps: {len(steps)} rows" in out
    finally:
        copy.dispose()


def test_a_backup_never_overwrites_a_file_unless_forced(sqlite_url, tmp_path, backup):
    Database.open(sqlite_url).dispose()
    path = tmp_path / "backup.db"
    path.write_bytes(b"yesterday's backup")

    code, out, err = backup(sqlite_url, path)
    assert code == 1 and "exists" in err and "--force" in err
    assert path.read_bytes() == b"yesterday's backup"

    code, out, err = backup(sqlite_url, path, "--force")
    assert code == 0, err
    assert sqlite_integrity_errors(path) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["backup.db", "cobot.db"]  # no leftovers


def test_backing_up_a_database_that_is_not_there_says_so_and_creates_nothing(tmp_path, backup):
    missing = tmp_path / "nowhere" / "cobot.db"
    code, out, err = backup(f"sqlite:///{missing}", tmp_path / "backup.db")
    assert code == 1 and f"there is no database at {missing}" in err
    assert not missing.exists() and not (tmp_path / "backup.db").exists()


def test_backing_up_postgresql_without_pg_dump_says_what_to_install(tmp_path, backup, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path))  # no pg_dump on it
    code, out, err = backup("postgresql+psycopg://cobot@127.0.0.1:1/cobot", tmp_path / "backup.dump")
    assert code == 1 and "pg_dump" in err and "postgresql-client" in err
    assert not (tmp_path / "backup.dump").exists()
