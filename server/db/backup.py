"""A consistent copy of the database, taken while servers and workers go on writing to it.

SQLite: SQLite's online backup API copies the database as of one read transaction (in WAL mode
writers are not held up meanwhile), into a temporary file that is checked with
``PRAGMA integrity_check`` and only then renamed to the destination: a backup that exists is
complete. PostgreSQL: ``pg_dump`` in its custom format (restore with ``pg_restore``), on a
snapshot that this module exports, so that the row counts it reports are those of the dump.

Usage::

    result = backup_database(settings.database_url, Path("cobot-2024-05-01.db"))
    print(result.size, result.revision, result.row_counts)
"""

from __future__ import annotations

import contextlib
import os
import shutil
import sqlite3
import subprocess
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from sqlalchemy import create_engine, text
from sqlalchemy.engine import URL, make_url


class BackupError(Exception):
    """The backup could not be taken; the message says why (nothing was written)."""


@dataclass
class BackupResult:
    path: Path
    backend: str
    """``sqlite`` or ``postgresql``."""
    size: int
    """Bytes written."""
    revision: str | None
    """The schema revision (Alembic) of the copy."""
    row_counts: dict[str, int] = field(default_factory=dict)
    """Rows per table in the copy (the Alembic version table left out)."""


def backup_database(url: str, destination: Path, force: bool = False) -> BackupResult:
    """Copy the database at ``url`` to ``destination``; :class:`BackupError` if it is not there,
    ``destination`` exists (unless ``force``), or the copy fails."""
    destination = Path(destination).expanduser()
    if destination.exists() and not force:
        raise BackupError(f"{destination} exists: choose another path, or --force to overwrite it")
    if not destination.parent.is_dir():
        raise BackupError(f"{destination.parent} is not a folder")
    parsed = make_url(url)
    backend = parsed.get_backend_name()
    if backend == "sqlite":
        return _backup_sqlite(parsed, destination, force)
    if backend == "postgresql":
        return _backup_postgresql(parsed, destination, force)
    raise BackupError(f"cannot back up a {backend} database: only SQLite and PostgreSQL")


@contextlib.contextmanager
def _temporary_beside(destination: Path) -> Iterator[Path]:
    """A path next to ``destination`` to write to; it is removed unless :func:`_publish` took it."""
    fd, name = tempfile.mkstemp(prefix=f".{destination.name}.", suffix=".partial", dir=destination.parent)
    os.close(fd)
    temporary = Path(name)
    try:
        yield temporary
    finally:
        temporary.unlink(missing_ok=True)


def _publish(temporary: Path, destination: Path, force: bool) -> int:
    """Make the finished copy durable, then give it its name (never replacing a file that appeared
    meanwhile, unless ``force``); its size."""
    with open(temporary, "rb") as f:
        os.fsync(f.fileno())
    if force:
        os.replace(temporary, destination)
    else:
        try:
            os.link(temporary, destination)  # fails if the name is taken, unlike a rename
        except FileExistsError:
            raise BackupError(f"{destination} exists: choose another path, "
                              "or --force to overwrite it") from None
    return destination.stat().st_size


# -- SQLite ------------------------------------------------------------------------------------


def sqlite_integrity_errors(path: Path) -> list[str]:
    """What ``PRAGMA integrity_check`` and ``PRAGMA foreign_key_check`` find wrong with the SQLite
    database at ``path`` (empty: nothing)."""
    connection = sqlite3.connect(path)
    try:
        problems = [row[0] for row in connection.execute("PRAGMA integrity_check")]
        problems = [] if problems == ["ok"] else problems
        problems += [f"{table} row {rowid} refers to a missing {parent} row"
                     for table, rowid, parent, _ in connection.execute("PRAGMA foreign_key_check")]
        return problems
    finally:
        connection.close()


def _backup_sqlite(url: URL, destination: Path, force: bool) -> BackupResult:
    if not url.database or url.database == ":memory:" or url.database.startswith("file:"):
        raise BackupError(f"cannot back up the SQLite database {url.database or ':memory:'!r}: "
                          "give COBOT_DATABASE_URL a file path")
    source_path = Path(url.database).expanduser()
    if not source_path.is_file():
        raise BackupError(f"there is no database at {source_path}")
    if destination.exists() and destination.resolve() == source_path.resolve():
        raise BackupError(f"{destination} is the database itself")
    with _temporary_beside(destination) as temporary:
        source = sqlite3.connect(source_path, timeout=30)
        try:
            copy = sqlite3.connect(temporary)
            try:
                # All pages in one step: one read transaction, so one consistent state (a backup in
                # several steps starts over whenever another connection writes).
                source.backup(copy)
                # A single self-contained file, not one that wants a -wal beside it.
                copy.execute("PRAGMA journal_mode=DELETE")
                revision, counts = _sqlite_contents(copy)
            finally:
                copy.close()
        except sqlite3.Error as exc:
            raise BackupError(f"could not copy {source_path}: {exc}") from exc
        finally:
            source.close()
        problems = sqlite_integrity_errors(temporary)
        if problems:
            raise BackupError(f"the copy of {source_path} fails its integrity check: "
                              f"{'; '.join(problems[:5])}")
        size = _publish(temporary, destination, force)
    return BackupResult(destination, "sqlite", size, revision, counts)


def _sqlite_contents(connection: sqlite3.Connection) -> tuple[str | None, dict[str, int]]:
    tables = [row[0] for row in connection.execute(
        "SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%' ORDER BY name")]
    revision = None
    if "alembic_version" in tables:
        revision = connection.execute("SELECT version_num FROM alembic_version").fetchone()
        revision = revision[0] if revision else None
    counts = {table: connection.execute(f'SELECT count(*) FROM "{table}"').fetchone()[0]
              for table in tables if table != "alembic_version"}
    return revision, counts


# -- PostgreSQL --------------------------------------------------------------------------------


def _backup_postgresql(url: URL, destination: Path, force: bool) -> BackupResult:
    pg_dump = shutil.which("pg_dump")
    if pg_dump is None:
        raise BackupError("backing up PostgreSQL needs pg_dump, which is not on PATH: install the "
                          "PostgreSQL client (Debian: apt-get install postgresql-client), of the "
                          "server's major version or newer")
    # The password goes in the environment, not on pg_dump's command line (where ps shows it).
    env = {**os.environ, **({"PGPASSWORD": url.password} if url.password else {})}
    libpq_url = url.set(drivername="postgresql", password=None).render_as_string(hide_password=False)
    engine = create_engine(url, isolation_level="REPEATABLE READ")
    try:
        with engine.connect() as connection, _temporary_beside(destination) as temporary:
            # pg_dump reads the snapshot of this transaction, which is held open until it is done.
            snapshot = connection.execute(text("SELECT pg_export_snapshot()")).scalar_one()
            revision, counts = _postgresql_contents(connection)
            done = subprocess.run([pg_dump, "--format=custom", f"--snapshot={snapshot}", "--no-password",
                                   f"--file={temporary}", f"--dbname={libpq_url}"],
                                  env=env, stdin=subprocess.DEVNULL, capture_output=True, text=True)
            if done.returncode != 0:
                raise BackupError(f"pg_dump failed (exit code {done.returncode}): {done.stderr.strip()}")
            size = _publish(temporary, destination, force)
    except BackupError:
        raise
    except Exception as exc:  # noqa: BLE001 - e.g. the server is unreachable
        raise BackupError(f"could not back up {url.render_as_string(hide_password=True)}: {exc}") from exc
    finally:
        engine.dispose()
    return BackupResult(destination, "postgresql", size, revision, counts)


def _postgresql_contents(connection) -> tuple[str | None, dict[str, int]]:
    tables = list(connection.execute(text(
        "SELECT table_name FROM information_schema.tables WHERE table_schema = current_schema() "
        "AND table_type = 'BASE TABLE' ORDER BY table_name")).scalars())
    revision = None
    if "alembic_version" in tables:
        revision = connection.execute(text("SELECT version_num FROM alembic_version")).scalar()
    counts = {table: connection.execute(text(f'SELECT count(*) FROM "{table}"')).scalar_one()
              for table in tables if table != "alembic_version"}
    return revision, counts
