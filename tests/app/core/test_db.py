"""The database layer: write transactions lock up front, reads never lock, busy becomes
DatabaseBusy, SQLite's work runs on the bound event loop, and the pragmas are set."""

from __future__ import annotations

import asyncio
import sqlite3
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
from pydantic import ValidationError
from sqlalchemy import text

from app.core import db as db_module
from app.core.config import Settings
from app.core.db import Database, DatabaseBusy


@pytest.fixture
def db(database_url: str) -> Iterator[Database]:
    database = Database(database_url, pool_size=2)
    yield database
    database.dispose()


def _other_connection(database_url: str) -> sqlite3.Connection:
    path = Path(database_url.removeprefix("sqlite:///"))
    return sqlite3.connect(path, isolation_level=None, timeout=0.05)


def test_a_write_transaction_holds_the_write_lock_from_its_start(
    db: Database, database_url: str
) -> None:
    other = _other_connection(database_url)
    with db.write() as session:
        session.execute(text("SELECT count(*) FROM participants"))  # only a read so far
        with pytest.raises(sqlite3.OperationalError, match="locked"):
            other.execute("BEGIN IMMEDIATE")
    other.execute("BEGIN IMMEDIATE")  # free again after the commit
    other.execute("ROLLBACK")
    other.close()


def test_reads_take_no_lock(db: Database, database_url: str) -> None:
    other = _other_connection(database_url)
    with db.read() as session:
        session.execute(text("SELECT count(*) FROM participants"))
        other.execute("BEGIN IMMEDIATE")  # a writer goes ahead beside the reader
        other.execute("DELETE FROM events")
        other.execute("COMMIT")
    other.close()


def test_a_held_lock_becomes_database_busy_and_nothing_is_written(
    database_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(db_module, "SQLITE_BUSY_TIMEOUT_MS", 100)
    database = Database(database_url, pool_size=1)
    other = _other_connection(database_url)
    other.execute("BEGIN IMMEDIATE")
    with pytest.raises(DatabaseBusy, match="locked"):
        with database.write() as session:
            session.execute(text("DELETE FROM events"))
    other.execute("ROLLBACK")
    other.close()
    with database.write() as session:  # usable again
        session.execute(text("SELECT 1"))
    database.dispose()


def test_sqlite_work_runs_on_the_bound_event_loop(db: Database) -> None:
    threads: list[str] = []

    def work() -> int:
        threads.append(threading.current_thread().name)
        with db.read() as session:
            return int(session.execute(text("SELECT 41 + 1")).scalar_one())

    async def main() -> tuple[int, int]:
        db.bind(asyncio.get_running_loop())
        from_request = await db.run(work)
        from_thread = await asyncio.to_thread(db.call, work)  # e.g. the milestone thread
        return from_request, from_thread

    assert asyncio.run(main()) == (42, 42)
    assert threads == [threading.main_thread().name] * 2


def test_the_sqlite_pragmas(database_url: str) -> None:
    for setting, expected in (("full", 2), ("normal", 1)):
        database = Database(database_url, sqlite_synchronous=setting)
        with database.read() as session:
            assert session.execute(text("PRAGMA synchronous")).scalar_one() == expected
            assert session.execute(text("PRAGMA journal_mode")).scalar_one() == "wal"
            assert session.execute(text("PRAGMA foreign_keys")).scalar_one() == 1
        database.dispose()
    with pytest.raises(ValueError, match="sqlite_synchronous"):
        Database(database_url, sqlite_synchronous="off")
    with pytest.raises(ValidationError):
        Settings(sqlite_synchronous="off")
    with pytest.raises(ValueError, match="pool_size"):
        Database(database_url, pool_size=0)
