"""Engines and sessions for SQLite (the embedded default) and PostgreSQL."""

from __future__ import annotations

from pathlib import Path

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session, sessionmaker


def make_engine(url: str, for_writing: bool = True) -> Engine:
    """An engine for ``url``. SQLite gets WAL, foreign keys and a busy timeout, and its folder
    is created; every connection of a PostgreSQL engine is checked before use.

    On SQLite a writing engine begins every transaction with ``BEGIN IMMEDIATE`` (writers queue
    up instead of deadlocking); a reading one (``for_writing=False``) with a plain ``BEGIN``, so
    that in WAL mode reads never wait for a writer."""
    parsed = make_url(url)
    if parsed.get_backend_name() == "sqlite":
        if parsed.database and parsed.database != ":memory:":
            Path(parsed.database).expanduser().parent.mkdir(parents=True, exist_ok=True)
        engine = create_engine(url, connect_args={"check_same_thread": False, "timeout": 30})

        @event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_connection, _record) -> None:
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA foreign_keys=ON")
            cursor.execute("PRAGMA synchronous=NORMAL")
            cursor.execute("PRAGMA busy_timeout=30000")
            cursor.close()

        @event.listens_for(engine, "begin")
        def _sqlite_begin_immediate(connection) -> None:
            # Take the write lock at BEGIN: two read-then-write transactions can then never
            # deadlock on the upgrade from a read to a write lock.
            connection.exec_driver_sql("BEGIN IMMEDIATE" if for_writing else "BEGIN")

        # Let the "begin" event issue BEGIN itself.
        @event.listens_for(engine, "connect")
        def _no_autobegin(dbapi_connection, _record) -> None:
            dbapi_connection.isolation_level = None

        return engine
    return create_engine(url, pool_pre_ping=True)


def make_session_factory(engine: Engine) -> sessionmaker[Session]:
    return sessionmaker(engine, expire_on_commit=False)
