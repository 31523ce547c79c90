"""Engines and sessions for SQLite (the embedded default) and PostgreSQL, and how to tell an
unavailable database (stopped, restarting, unreachable) from a statement that is wrong."""

from __future__ import annotations

from pathlib import Path

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.exc import DBAPIError, InterfaceError, OperationalError
from sqlalchemy.orm import Session, sessionmaker


def make_engine(url: str, for_writing: bool = True) -> Engine:
    """An engine for ``url``. SQLite gets WAL, foreign keys and a busy timeout, and its folder
    is created; every connection of a PostgreSQL engine is checked before use
    (``pool_pre_ping``), so that after a restart of PostgreSQL the pool's dead connections are
    replaced instead of failing a request each: the first request after the restart succeeds.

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


def database_unavailable(exc: BaseException) -> bool:
    """Whether ``exc`` says that the database cannot be used right now (PostgreSQL stopped,
    starting, restarting or unreachable, a connection it dropped, SQLite locked beyond its busy
    timeout) rather than that the statement or its data is wrong: the same work may succeed once
    the database is back. (psycopg and sqlite3 raise ``OperationalError`` for all of these;
    SQLAlchemy marks any error it recognised as a lost connection ``connection_invalidated``.)"""
    return isinstance(exc, (OperationalError, InterfaceError)) or (
        isinstance(exc, DBAPIError) and exc.connection_invalidated)
