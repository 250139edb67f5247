"""One server process per SQLite file.

Playback state, sign-in limits and enrolment balance live in the serving process; two
processes on one SQLite file would split them (and SQLite serialises their writers anyway).
`serve` holds an exclusive lock on a file beside the database for its whole life; a second
`serve` finds it taken and exits at once. The operating system releases the lock when the
process ends in any way, SIGKILL included, so a crashed server never blocks its restart.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path
from typing import IO

from sqlalchemy.engine import make_url

LOCK_SUFFIX = ".serve-lock"


class ServerAlreadyRunning(RuntimeError):
    """Another live process serves this SQLite database."""


def lock_path(database: Path) -> Path:
    return database.with_name(database.name + LOCK_SUFFIX)


def hold_database(database_url: str) -> IO[str] | None:
    """Lock a SQLite database for this process (kept until it exits); None for PostgreSQL,
    which several processes may share behind a sticky proxy."""
    url = make_url(database_url)
    if url.get_backend_name() != "sqlite" or not url.database or url.database == ":memory:":
        return None
    database = Path(url.database).resolve()
    database.parent.mkdir(parents=True, exist_ok=True)
    handle = open(lock_path(database), "a+", encoding="utf-8")  # noqa: SIM115 - held for life
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.seek(0)
        holder = handle.read().strip() or "unknown"
        handle.close()
        raise ServerAlreadyRunning(
            f"another server (process {holder}) is already serving {database}; one process per "
            "SQLite file: stop it first, or use PostgreSQL to run several behind a proxy"
        ) from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"{os.getpid()}\n")
    handle.flush()
    return handle
