"""The database: SQLite (WAL, busy timeout, foreign keys) or PostgreSQL, and its transactions.

Two kinds of transaction, both short and owned by the caller:
- `Database.read()`: no locks. On SQLite a deferred transaction reads one snapshot beside any
  writer (WAL); on PostgreSQL plain reads never lock rows.
- `Database.write()`: on SQLite it takes the write lock up front (`BEGIN IMMEDIATE`), so a
  transaction that has read can never fail to upgrade to a write ("database is locked"); on
  PostgreSQL, the data access of a write locks the participant's row (`SELECT ... FOR UPDATE`),
  so one participant's steps serialise.

Where the participant's requests run them (`run`, and `call` from other threads):
- SQLite: on the server's event loop, one after the other. A participant's read or write takes
  well under a millisecond and never waits (one process owns the file, WAL readers never block),
  while handing it to a worker thread costs more than the work itself: measured, the state poll
  served 930 requests/s through the thread pool and 1940/s on the loop. All writes then come
  from one thread, so writers never queue for SQLite's lock (whose busy handler sleeps up to
  100 ms between tries); the busy timeout is left for other processes, e.g. a backup.
- PostgreSQL: on a pool of worker threads (each a pooled connection), as its round trips wait
  on the network and its writers run concurrently.
"""

from __future__ import annotations

import asyncio
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TypeVar

from sqlalchemy import Engine, create_engine, event
from sqlalchemy.engine import make_url
from sqlalchemy.exc import DBAPIError
from sqlalchemy.orm import Session, sessionmaker

# Long enough for another process's short transaction; short enough that the event loop, which
# runs SQLite's transactions, is never held up long: past it the request gets a 503 to retry.
SQLITE_BUSY_TIMEOUT_MS = 2_000
# Threads beside the request workers that use the database: playback milestones, viewer
# events, viewer connections (the hub reads a new viewer's scene), the experimenter's pages.
BACKGROUND_CONNECTIONS = 8
POOL_TIMEOUT_S = 10.0
_BEGIN_OPTION = "sqlite_begin"
T = TypeVar("T")


class DatabaseBusy(Exception):
    """The database could not take this transaction now (locked, serialisation failure, a
    dropped connection).

    Nothing was stored: the transaction was rolled back, so the request may be retried.
    """


def _is_busy(exc: DBAPIError) -> bool:
    if exc.connection_invalidated:  # the server restarted or dropped us: a new one next time
        return True
    text = str(exc.orig).lower()
    # SQLite: another process held the write lock past the busy timeout. PostgreSQL:
    # serialization_failure (40001) or deadlock_detected (40P01).
    code = getattr(exc.orig, "sqlstate", None) or getattr(exc.orig, "pgcode", None)
    return "database is locked" in text or "database is busy" in text or code in {"40001", "40P01"}


class Database:
    """An engine with its read and write transactions, and where to run them."""

    def __init__(self, url: str, *, pool_size: int = 8, sqlite_synchronous: str = "full") -> None:
        if pool_size < 1:
            raise ValueError("pool_size must be at least 1")
        self.url = url
        self.is_sqlite = make_url(url).get_backend_name() == "sqlite"
        self.engine = make_engine(
            url,
            pool_size=pool_size + BACKGROUND_CONNECTIONS,
            sqlite_synchronous=sqlite_synchronous,
        )
        writer = (
            self.engine.execution_options(**{_BEGIN_OPTION: "IMMEDIATE"})
            if self.is_sqlite
            else self.engine
        )
        self._read = sessionmaker(self.engine, expire_on_commit=False, autoflush=False)
        self._write = sessionmaker(writer, expire_on_commit=False)
        # Should two threads write to SQLite at once, the second waits here, not in SQLite.
        self._write_lock = threading.Lock() if self.is_sqlite else None
        self._workers = (
            None
            if self.is_sqlite
            else ThreadPoolExecutor(max_workers=pool_size, thread_name_prefix="db")
        )
        self._loop: asyncio.AbstractEventLoop | None = None

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        """The event loop that serves requests (SQLite's transactions run on it)."""
        self._loop = loop

    async def run(self, fn: Callable[[], T]) -> T:
        """Run `fn` (short transactions) for a request: on the loop (SQLite) or a worker."""
        if self._workers is None:
            return fn()
        return await asyncio.get_running_loop().run_in_executor(self._workers, fn)

    def call(self, fn: Callable[[], T]) -> T:
        """Run `fn` from a thread other than the loop's and wait for it.

        On SQLite it runs on the loop, with the requests, so all writes come from one thread;
        without a bound loop (or on the loop itself) it runs right here.
        """
        loop = self._loop
        if self._workers is not None or loop is None or _on_loop(loop) or loop.is_closed():
            return fn()

        async def job() -> T:
            return fn()

        return asyncio.run_coroutine_threadsafe(job(), loop).result()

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

    def purge_deleted(self) -> tuple[int, int, int] | None:
        """After an erasure: no copy of the deleted rows left in the files (SQLite).

        Deleted content is overwritten as it is deleted (`secure_delete`, on every connection);
        the write-ahead log still holds the pages as they were, so it is copied into the
        database and emptied (a TRUNCATE checkpoint, which waits for readers as a writer does).
        Returns SQLite's (busy, log frames, checkpointed frames); None on PostgreSQL, whose
        deleted rows stay in its files until VACUUM (see docs/running-a-study.md).
        """
        if not self.is_sqlite:
            return None
        raw = self.engine.raw_connection()
        try:
            busy, log, done = raw.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchone()
        finally:
            raw.close()
        return int(busy), int(log), int(done)

    def dispose(self) -> None:
        """Stop the workers and close every pooled connection."""
        if self._workers is not None:
            self._workers.shutdown(wait=True)
        self.engine.dispose()


def _on_loop(loop: asyncio.AbstractEventLoop) -> bool:
    try:
        return asyncio.get_running_loop() is loop
    except RuntimeError:
        return False


SQLITE_SYNCHRONOUS = ("full", "normal")


def make_engine(
    database_url: str, *, pool_size: int = 5, sqlite_synchronous: str = "full"
) -> Engine:
    """Engine for the URL; on SQLite creates the folder and sets the pragmas and BEGIN mode.

    `sqlite_synchronous`: "full" flushes every commit to the disk before it returns (an
    acknowledged answer survives a power cut); "normal" leaves that to the operating system in
    WAL mode (a crashed process loses nothing, a power cut may lose the last commits).
    """
    if sqlite_synchronous not in SQLITE_SYNCHRONOUS:
        raise ValueError(f"sqlite_synchronous must be one of {SQLITE_SYNCHRONOUS}")
    url = make_url(database_url)
    options: dict[str, Any] = {"pool_size": pool_size, "max_overflow": 0}
    options["pool_timeout"] = POOL_TIMEOUT_S
    if url.get_backend_name() != "sqlite":
        # No pre-ping (a round trip per transaction): a connection found dropped fails its
        # transaction with DatabaseBusy (a 503 the page retries) and the pool starts afresh.
        return create_engine(database_url, **options)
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
        cursor.execute("PRAGMA secure_delete=ON")  # an erased row is overwritten, not left
        cursor.execute(f"PRAGMA synchronous={sqlite_synchronous.upper()}")
        cursor.close()

    @event.listens_for(engine, "begin")
    def _sqlite_begin(connection) -> None:  # type: ignore[no-untyped-def]
        mode = connection.get_execution_options().get(_BEGIN_OPTION, "DEFERRED")
        connection.exec_driver_sql(f"BEGIN {mode}")

    return engine
