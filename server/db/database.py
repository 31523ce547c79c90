"""The application's database handle: one engine and session factory per URL."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from sqlalchemy.orm import Session

from server.db.engine import make_engine, make_session_factory
from server.db.migrate import upgrade


class Database:
    """Usage::

        db = Database.open(settings.database_url)   # migrates to head first
        with db.transaction() as session:
            session.add(Demonstration(name="pick the duck"))
    """

    def __init__(self, url: str) -> None:
        self.url = url
        self.engine = make_engine(url)
        self.sessions = make_session_factory(self.engine)
        if self.engine.dialect.name == "sqlite":
            self.read_engine = make_engine(url, for_writing=False)
        else:
            self.read_engine = self.engine
        self.read_sessions = make_session_factory(self.read_engine)

    @classmethod
    def open(cls, url: str) -> Database:
        """Upgrade the schema at ``url`` to head, then connect."""
        upgrade(url)
        return cls(url)

    def session(self) -> Session:
        return self.sessions()

    def read_session(self) -> Session:
        """A session for reading only: on SQLite it never waits for a writer (nor blocks one)."""
        return self.read_sessions()

    @contextmanager
    def transaction(self) -> Iterator[Session]:
        """A session whose work is committed at the end of the block, or rolled back whole."""
        with self.sessions() as session, session.begin():
            yield session

    def dispose(self) -> None:
        self.engine.dispose()
        self.read_engine.dispose()
