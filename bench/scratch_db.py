"""A fresh, migrated database for a benchmark run: a new SQLite file, or the benchmark's
PostgreSQL database emptied (STUDY_BENCH_POSTGRES_URL, else STUDY_TEST_POSTGRES_URL)."""

from __future__ import annotations

import os
from pathlib import Path

from alembic import command

from app.core.migrate import alembic_config, upgrade_to_head


def fresh_database(kind: str, sqlite_path: Path) -> str | None:
    """The URL of an empty database at head; None for PostgreSQL without a configured URL."""
    if kind == "sqlite":
        url = f"sqlite:///{sqlite_path}"
    else:
        url = os.environ.get("STUDY_BENCH_POSTGRES_URL") or os.environ.get(
            "STUDY_TEST_POSTGRES_URL", ""
        )
        if not url:
            return None
        command.downgrade(alembic_config(url), "base")
    upgrade_to_head(url)
    return url
