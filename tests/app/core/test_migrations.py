"""The schema comes only from migrations, and the migrations match the models."""

from __future__ import annotations

from pathlib import Path

from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from sqlalchemy import inspect

from app.core.db import make_engine
from app.core.migrate import upgrade_to_head
from app.models import Base


def test_migrations_build_exactly_the_models(tmp_path: Path) -> None:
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


def test_a_participant_in_progress_keeps_their_status_through_the_rename(tmp_path: Path) -> None:
    from alembic import command
    from sqlalchemy import text

    from app.core.migrate import alembic_config

    url = f"sqlite:///{tmp_path / 'old.db'}"
    command.upgrade(alembic_config(url), "0009")
    engine = make_engine(url)
    with engine.begin() as connection:
        connection.execute(
            text(
                "INSERT INTO participants (token, seed, study_hash, url_params, step_index, "
                "created_at, kind, block_order, status, step_started_at) VALUES ('t', 1, 'h', "
                "'{}', 3, '2026-12-01 10:00:00', 'live', '[]', 'active', '2026-12-01 10:00:00')"
            )
        )
    upgrade_to_head(url)
    with engine.connect() as connection:
        assert connection.execute(text("SELECT status FROM participants")).scalar() == "in_progress"
    engine.dispose()
