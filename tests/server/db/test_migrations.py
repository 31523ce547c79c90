"""The migrations build exactly the schema the models describe, on SQLite and PostgreSQL."""

from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect

from server.db.engine import make_engine
from server.db.migrate import current_revision, head_revision, upgrade
from server.db.models import Base


def test_upgrade_to_head_matches_the_models(database_url):
    upgrade(database_url)
    engine = make_engine(database_url)
    try:
        assert current_revision(engine) == head_revision(database_url)
        with engine.connect() as connection:
            context = MigrationContext.configure(connection, opts={"compare_type": True})
            differences = compare_metadata(context, Base.metadata)
        assert differences == []
        tables = set(inspect(engine).get_table_names())
        assert {"demonstrations", "steps", "frames", "examples"} <= tables
    finally:
        engine.dispose()


def test_upgrade_is_idempotent(sqlite_url):
    upgrade(sqlite_url)
    upgrade(sqlite_url)
    engine = make_engine(sqlite_url)
    try:
        assert current_revision(engine) == head_revision(sqlite_url)
    finally:
        engine.dispose()


def test_sqlite_runs_in_wal_mode_with_foreign_keys(sqlite_url):
    upgrade(sqlite_url)
    engine = make_engine(sqlite_url)
    try:
        with engine.connect() as connection:
            assert connection.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
            assert connection.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    finally:
        engine.dispose()


def test_sqlite_reads_do_not_wait_for_a_writer(sqlite_url):
    """A write transaction holds SQLite's write lock; a read session still answers at once."""
    import time

    from server.db.database import Database
    from server.db.models import Demonstration

    database = Database.open(sqlite_url)
    try:
        with database.transaction() as session:
            session.add(Demonstration(name="committed"))
        writer = database.session()
        writer.begin()
        writer.add(Demonstration(name="in flight"))
        writer.flush()  # holds the write lock until commit
        try:
            started = time.monotonic()
            with database.read_session() as reader:
                names = [d.name for d in reader.query(Demonstration).all()]
            assert time.monotonic() - started < 1.0
            assert names == ["committed"]  # and it does not see the uncommitted row
        finally:
            writer.rollback()
            writer.close()
    finally:
        database.dispose()


def test_processes_upgrading_a_fresh_database_at_once_all_succeed(database_url):
    """A server and its workers start together on an empty database (docker compose up): one
    migrates, the others wait for it and find the schema at head."""
    import subprocess
    import sys

    code = f"from server.db.migrate import upgrade; upgrade({database_url!r})"
    processes = [subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE) for _ in range(4)]
    errors = [process.communicate(timeout=120)[1].decode() for process in processes]
    assert [process.returncode for process in processes] == [0] * 4, "\n".join(errors)
    engine = make_engine(database_url)
    try:
        assert current_revision(engine) == head_revision(database_url)
    finally:
        engine.dispose()
