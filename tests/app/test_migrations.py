"""The schema comes only from migrations, and the migrations match the models."""

from __future__ import annotations

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect

from app.core.db import make_engine
from app.core.migrate import upgrade_to_head
from app.models import Base


def test_migrations_build_exactly_the_models(tmp_path) -> None:  # type: ignore[no-untyped-def]
    url = f"sqlite:///{tmp_path / 'fresh.db'}"
    upgrade_to_head(url)
    engine = make_engine(url)
    with engine.connect() as connection:
        diff = compare_metadata(MigrationContext.configure(connection), Base.metadata)
        mode = connection.exec_driver_sql("PRAGMA journal_mode").scalar()
    assert diff == []
    assert mode == "wal"
    assert set(inspect(engine).get_table_names()) >= {
        "participants",
        "trials",
        "section_plays",
        "rankings",
        "events",
        "alembic_version",
    }
    engine.dispose()
    upgrade_to_head(url)  # running again is a no-op
