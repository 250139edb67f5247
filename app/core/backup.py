"""Online backups of the SQLite database (SQLite's backup API) while participants keep working.

The copy is one consistent snapshot: in WAL mode the backup reads like any reader, so writers
are never blocked and never see an error. It is written next to its destination and renamed
into place only after SQLite's integrity check passed, so a backup file is always whole.
PostgreSQL has its own tool for this, pg_dump; `pg_dump_command` says how to call it.
"""

from __future__ import annotations

import os
import shlex
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path

from sqlalchemy.engine import make_url

# All pages in one step: one read snapshot, during which writers go on (WAL). Copying in several
# steps would restart whenever a participant wrote in between, i.e. never finish under load.
BACKUP_PAGES_PER_STEP = -1
SQLITE_BUSY_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class BackupReport:
    """What a backup wrote."""

    path: Path
    size_bytes: int
    seconds: float
    participants: int


def sqlite_path(database_url: str) -> Path:
    """The file of a sqlite:/// URL; ValueError for other databases or in-memory ones."""
    url = make_url(database_url)
    if url.get_backend_name() != "sqlite":
        raise ValueError(f"not a SQLite database: {url.get_backend_name()}")
    if not url.database or url.database == ":memory:":
        raise ValueError("an in-memory SQLite database cannot be backed up")
    return Path(url.database)


def backup_sqlite(database_url: str, out: Path) -> BackupReport:
    """Copy the live database to `out` (which must not exist yet) and check the copy."""
    source_path = sqlite_path(database_url)
    if not source_path.exists():
        raise ValueError(f"the database {source_path} does not exist")
    out = Path(out)
    if out.exists():
        raise ValueError(f"{out} exists already; choose a new file name")
    if not out.parent.is_dir():
        raise ValueError(f"the folder {out.parent} does not exist")
    partial = out.with_name(f".{out.name}.partial")
    partial.unlink(missing_ok=True)
    started = time.perf_counter()
    source = sqlite3.connect(source_path, timeout=SQLITE_BUSY_TIMEOUT_S)
    target = sqlite3.connect(partial)
    try:
        source.backup(target, pages=BACKUP_PAGES_PER_STEP)
        target.execute("PRAGMA journal_mode=DELETE")  # one self-contained file
        problems = [row[0] for row in target.execute("PRAGMA integrity_check")]
        if problems != ["ok"]:
            raise RuntimeError(f"the backup failed SQLite's integrity check: {problems[:5]}")
        participants = _count_participants(target)
    except BaseException:
        target.close()
        partial.unlink(missing_ok=True)
        raise
    finally:
        source.close()
    target.close()
    os.replace(partial, out)
    return BackupReport(
        path=out,
        size_bytes=out.stat().st_size,
        seconds=time.perf_counter() - started,
        participants=participants,
    )


def _count_participants(connection: sqlite3.Connection) -> int:
    try:
        return int(connection.execute("SELECT count(*) FROM participants").fetchone()[0])
    except sqlite3.OperationalError:  # a database without the study's tables yet
        return 0


def pg_dump_command(database_url: str, out: Path) -> str:
    """The pg_dump call that backs up this PostgreSQL database (password left to PGPASSWORD)."""
    url = make_url(database_url)
    parts = ["pg_dump", "--format=custom", f"--file={out}"]
    if url.host:
        parts.append(f"--host={url.host}")
    if url.port:
        parts.append(f"--port={url.port}")
    if url.username:
        parts.append(f"--username={url.username}")
    parts.append(url.database or "")
    return shlex.join(parts)
