"""The database: SQLite (WAL, busy timeout, foreign keys) or PostgreSQL, and its transactions.

Two kinds of transaction, both short and owned by the caller:
- `Database.read()`: no locks. On SQLite a deferred transaction reads one snapshot beside any
  writer (WAL); on PostgreSQL plain reads never lock rows.
- `Database.write()`: on SQLite it takes the write lock up front (`BEGIN IMMEDIATE`), so a
  transaction that has read can never fail to upgrade to a write ("database is locked"), and
  writers of this process queue on a lock of their own instead of SQLite's sleeping busy
  handler (which made waits of up to 100 ms per retry); the busy timeout is left for other
  processes (a backup, a second server). On PostgreSQL, the data access of a write locks the
  participant's row (`SELECT ... FOR UPDATE`), so one participant's steps serialise.

The connection pool holds one connection per worker thread plus the background threads, so a
request never waits for a connection while a thread is free.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.exc import DBAPIError
from sqlalchemy.orm import Session, sessionmaker

SQLITE_BUSY_TIMEOUT_MS = 10_000
# Threads outside the request pool that use the database: playback milestones, viewer events,
# viewer connections (the hub reads a new viewer's scene), start-up and health checks.
BACKGROUND_CONNECTIONS = 6
POOL_TIMEOUT_S = 10.0
_BEGIN_OPTION = "sqlite_begin"


class DatabaseBusy(Exception):
    """The database could not take this transaction now (locked, serialisation failure).

    Nothing was stored: the transaction was rolled back, so the request may be retried.
    """


def _is_busy(exc: DBAPIError) -> bool:
    text = str(exc.orig).lower()
    # SQLite: another process held the write lock past the busy timeout. PostgreSQL:
    # serialization_failure (40001) or deadlock_detected (40P01).
    code = getattr(exc.orig, "sqlstate", None) or getattr(exc.orig, "pgcode", None)
    return "database is locked" in text or "database is busy" in text or code in {"40001", "40P01"}


class Database:
    """An engine with its read and write transactions."""

    def __init__(self, url: str, *, pool_size: int = 16) -> None:
        if pool_size < 1:
            raise ValueError("pool_size must be at least 1")
        self.url = url
        self.is_sqlite = make_url(url).get_backend_name() == "sqlite"
        self.engine = make_engine(url, pool_size=pool_size + BACKGROUND_CONNECTIONS)
        writer = (
            self.engine.execution_options(**{_BEGIN_OPTION: "IMMEDIATE"})
            if self.is_sqlite
            else self.engine
        )
        self._read = sessionmaker(self.engine, expire_on_commit=False, autoflush=False)
        self._write = sessionmaker(writer, expire_on_commit=False)
        # One writer at a time on SQLite anyway; queueing here wakes the next at once.
        self._write_lock = threading.Lock() if self.is_sqlite else None

    @contextmanager
    def read(self) -> Iterator[Session]:
        """A read-only transaction (never locks rows); rolled back at the end."""
        session = self._read()
        try:
            yield session
        except DBAPIError as exc:
            session.rollback()
            if _is_busy(exc):
                raise DatabaseBusy(str(exc.orig)) from exc
            raise
        finally:
            session.close()

    @contextmanager
    def write(self) -> Iterator[Session]:
        """A write transaction: committed on success, rolled back on any error."""
        lock = self._write_lock
        if lock is not None:
            lock.acquire()
        session = self._write()
        try:
            yield session
            session.commit()
        except DBAPIError as exc:
            session.rollback()
            if _is_busy(exc):
                raise DatabaseBusy(str(exc.orig)) from exc
            raise
        except BaseException:
            session.rollback()
            raise
        finally:
            session.close()
            if lock is not None:
                lock.release()

    def dispose(self) -> None:
        """Close every pooled connection."""
        self.engine.dispose()


def make_engine(database_url: str, *, pool_size: int = 5) -> Engine:
    """Engine for the URL; on SQLite creates the folder and sets the pragmas and BEGIN mode."""
    url = make_url(database_url)
    options: dict[str, Any] = {"pool_size": pool_size, "max_overflow": 0}
    options["pool_timeout"] = POOL_TIMEOUT_S
    if url.get_backend_name() != "sqlite":
        return create_engine(database_url, pool_pre_ping=True, **options)
    if url.database and url.database != ":memory:":
        Path(url.database).parent.mkdir(parents=True, exist_ok=True)
    engine = create_engine(
        database_url,
        connect_args={"check_same_thread": False, "timeout": SQLITE_BUSY_TIMEOUT_MS / 1000},
        **options,
    )

    @event.listens_for(engine, "connect")
    def _sqlite_connect(dbapi_connection, _record) -> None:  # type: ignore[no-untyped-def]
        # The driver's own transaction handling is off: `_sqlite_begin` emits BEGIN itself.
        dbapi_connection.isolation_level = None
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")  # readers never wait for the writer
        cursor.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _sqlite_begin(connection) -> None:  # type: ignore[no-untyped-def]
        mode = connection.get_execution_options().get(_BEGIN_OPTION, "DEFERRED")
        connection.exec_driver_sql(f"BEGIN {mode}")

    return engine
