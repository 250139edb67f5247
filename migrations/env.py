"""Alembic environment: URL from Settings (or the caller's config), metadata from app.models."""

from __future__ import annotations

from alembic import context
from sqlalchemy import text

from app.core.config import get_settings
from app.core.db import make_engine
from app.models import Base

config = context.config
target_metadata = Base.metadata
# Several server processes may start at once on one PostgreSQL database: each migrates it
# under this advisory lock (held until its transaction ends), so they run one after the other
# and the later ones find it at head. SQLite's migration transaction locks the file itself.
MIGRATION_LOCK_ID = 0x57D1_0001


def _database_url() -> str:
    return config.attributes.get("database_url") or get_settings().database_url


def run_migrations_offline() -> None:
    context.configure(url=_database_url(), target_metadata=target_metadata, literal_binds=True)
    with context.begin_transaction():
        context.run_migrations()


def run_migrations_online() -> None:
    engine = make_engine(_database_url())
    with engine.connect() as connection:
        # render_as_batch lets later migrations alter SQLite tables.
        context.configure(
            connection=connection, target_metadata=target_metadata, render_as_batch=True
        )
        with context.begin_transaction():
            if connection.dialect.name == "postgresql":
                connection.execute(
                    text("SELECT pg_advisory_xact_lock(:id)"), {"id": MIGRATION_LOCK_ID}
                )
            context.run_migrations()
    engine.dispose()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
