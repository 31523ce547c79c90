"""Alembic environment: the URL comes from the caller (``server.db.migrate``) or the settings."""

from alembic import context
from sqlalchemy import text

from server.db.engine import make_engine
from server.db.models import Base

config = context.config

MIGRATION_LOCK = 0x636F626F74  # "cobot": the PostgreSQL advisory lock that serialises upgrades


def database_url() -> str:
    url = config.attributes.get("database_url")
    if url is None:
        from server.core.config import Settings

        url = Settings().database_url
    return url


def run_migrations_offline() -> None:
    context.configure(url=database_url(), target_metadata=Base.metadata, literal_binds=True,
                      render_as_batch=True)
    with context.begin_transaction():
        context.run_migrations()


def run_migrations_online() -> None:
    engine = make_engine(database_url())
    with engine.connect() as connection:
        # A server and its workers start together on a fresh database: one migrates, the others
        # wait and then find it at head. All migrations run in one transaction that they cannot
        # enter together: PostgreSQL's under an advisory lock; SQLite's begins with BEGIN
        # IMMEDIATE (server.db.engine), once Alembic is told that SQLite's DDL is transactional.
        context.configure(connection=connection, target_metadata=Base.metadata,
                          render_as_batch=True, compare_type=True, transactional_ddl=True)
        with context.begin_transaction():
            if connection.dialect.name == "postgresql":
                connection.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": MIGRATION_LOCK})
            context.run_migrations()
    engine.dispose()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
