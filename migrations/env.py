"""Alembic environment: the URL comes from the caller (``server.db.migrate``) or the settings."""

from alembic import context
from server.db.engine import make_engine
from server.db.models import Base

config = context.config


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
        context.configure(connection=connection, target_metadata=Base.metadata,
                          render_as_batch=True, compare_type=True)
        with context.begin_transaction():
            context.run_migrations()
    engine.dispose()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
