"""Online backups while a crowd takes the study, and a restore from one.

The backup is `python -m app backup --out FILE`; the restore is what the README says: stop the
server, put the backup in the database's place (without the old -wal and -shm files), start.
The crowd is held at checkpoints (tests/support/checkpoints.py), so the backups always run while
it is mid-study however slow the machine, and each backup's content can be bounded exactly.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
import sys
import threading
from pathlib import Path

import httpx

from app.core.backup import backup_sqlite
from app.simulate.crowd import CrowdReport, crowd
from app.simulate.walker import ParticipantRun, Walker
from tests.support.checkpoints import Checkpoints, held
from tests.support.load import ServerFactory
from tests.support.paths import REPO_ROOT
from tests.support.stored import read_stored

PARTICIPANTS = 20
# Before which of the load study's 18 rankings the crowd waits for a backup to start.
RANKINGS_PER_PARTICIPANT = 18
BACKUP_CHECKPOINTS = (3, 8, 13)
ADMIN = ("admin", "load-test-password")


def backup_command(database_url: str, out: Path) -> tuple[list[str], dict[str, str]]:
    env = {**os.environ, "STUDY_DATABASE_URL": database_url}
    return [sys.executable, "-m", "app", "backup", "--out", str(out)], env


def run_backup(database_url: str, out: Path) -> subprocess.CompletedProcess[str]:
    command, env = backup_command(database_url, out)
    return subprocess.run(
        command, cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=120
    )


def counts_in(path: Path) -> tuple[int, int]:
    """(participants, rankings) of a backup, after SQLite's own consistency checks."""
    with sqlite3.connect(path) as connection:
        assert connection.execute("PRAGMA integrity_check").fetchone() == ("ok",)
        assert connection.execute("PRAGMA foreign_key_check").fetchall() == []
        participants = connection.execute("SELECT count(*) FROM participants").fetchone()[0]
        rankings = connection.execute("SELECT count(*) FROM rankings").fetchone()[0]
        return int(participants), int(rankings)


def test_backups_while_participants_work_and_a_restore(
    tmp_path: Path, server_factory: ServerFactory
) -> None:
    from app.core.migrate import upgrade_to_head

    live = tmp_path / "live" / "study.db"
    live.parent.mkdir()
    url = f"sqlite:///{live}"
    upgrade_to_head(url)
    server = server_factory(url)
    server.start()
    checkpoints = Checkpoints(BACKUP_CHECKPOINTS, PARTICIPANTS)
    done: dict[str, tuple[list[ParticipantRun], CrowdReport]] = {}
    walkers = threading.Thread(
        target=lambda: done.update(
            result=crowd(
                server.base_url,
                PARTICIPANTS,
                url_params=lambda i: {"participant_label": f"backup-{i}"},
                walker=held(Walker, checkpoints),
            )
        )
    )
    walkers.start()
    bounds = [*((at - 1) * PARTICIPANTS for at in BACKUP_CHECKPOINTS)]
    bounds.append(RANKINGS_PER_PARTICIPANT * PARTICIPANTS)
    rankings_seen = []
    try:
        for k in range(len(BACKUP_CHECKPOINTS)):
            checkpoints.wait_until_held(k)  # everybody has made exactly bounds[k] rankings
            command, env = backup_command(url, tmp_path / f"during-{k}.db")
            backup = subprocess.Popen(
                command,
                cwd=REPO_ROOT,
                env=env,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                text=True,
            )
            checkpoints.release(k)  # the crowd writes while the backup runs...
            stdout, stderr = backup.communicate(timeout=120)
            assert backup.returncode == 0, stderr
            assert "integrity check ok" in stdout
            participants, rankings = counts_in(tmp_path / f"during-{k}.db")
            assert participants == PARTICIPANTS
            # ...and cannot pass the next checkpoint before the backup has finished.
            assert bounds[k] <= rankings <= bounds[k + 1], (k, rankings)
            rankings_seen.append(rankings)
    finally:
        checkpoints.release_all()
        walkers.join(timeout=300)
    assert not walkers.is_alive(), "somebody got stuck"
    _runs, report = done["result"]
    assert report.finished == PARTICIPANTS and report.status_5xx == 0 and report.errors == ()
    assert rankings_seen == sorted(rankings_seen)

    final = tmp_path / "final.db"
    assert run_backup(url, final).returncode == 0
    before = httpx.get(f"{server.base_url}/api/admin/participants", auth=ADMIN).json()
    server.stop()

    # Restore into a fresh folder, as on a new machine.
    restored = tmp_path / "restored" / "study.db"
    restored.parent.mkdir()
    shutil.copy(final, restored)
    assert not restored.with_name("study.db-wal").exists()
    again = server_factory(f"sqlite:///{restored}")
    again.start()
    after = httpx.get(f"{again.base_url}/api/admin/participants", auth=ADMIN).json()
    again.stop()
    assert after == before
    assert before["completed"] == PARTICIPANTS
    assert counts_in(restored) == (PARTICIPANTS, RANKINGS_PER_PARTICIPANT * PARTICIPANTS)
    assert read_stored(f"sqlite:///{restored}") == read_stored(url)


def test_backup_refuses_what_it_cannot_do(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'missing.db'}"
    missing = run_backup(url, tmp_path / "out.db")
    assert missing.returncode == 2 and "does not exist" in missing.stderr
    existing = tmp_path / "existing.db"
    existing.write_text("keep me")
    live = tmp_path / "live.db"
    sqlite3.connect(live).close()
    refused = run_backup(f"sqlite:///{live}", existing)
    assert refused.returncode == 2 and "exists already" in refused.stderr
    assert existing.read_text() == "keep me"
    postgres = run_backup("postgresql+psycopg://study:secret@db.example:5433/study", tmp_path / "x")
    assert postgres.returncode == 2
    assert "pg_dump --format=custom" in postgres.stderr and "--port=5433" in postgres.stderr
    assert "secret" not in postgres.stderr
    nowhere = run_backup(f"sqlite:///{live}", tmp_path / "no" / "such" / "dir" / "b.db")
    assert nowhere.returncode == 2 and "does not exist" in nowhere.stderr


def test_a_backup_is_one_snapshot_while_a_write_is_in_flight(tmp_path: Path) -> None:
    """A writer's open transaction neither blocks the backup nor leaks into it."""
    live = tmp_path / "live.db"
    writer = sqlite3.connect(live, isolation_level=None)
    writer.execute("PRAGMA journal_mode=WAL")
    writer.execute("CREATE TABLE participants (id INTEGER PRIMARY KEY)")
    writer.executemany("INSERT INTO participants VALUES (?)", [(i,) for i in range(5)])
    writer.execute("BEGIN IMMEDIATE")  # holds the write lock, as a server mid-request does
    writer.executemany("INSERT INTO participants VALUES (?)", [(i,) for i in range(5, 9)])
    try:
        report = backup_sqlite(f"sqlite:///{live}", tmp_path / "during.db")
    finally:
        writer.execute("COMMIT")
    assert report.participants == 5  # the committed rows only
    after = backup_sqlite(f"sqlite:///{live}", tmp_path / "after.db")
    assert after.participants == 9
    writer.close()
