"""Online backups while a crowd takes the study, and a restore from one.

The backup is `python -m app backup --out FILE`; the restore is what the README says: stop the
server, put the backup in the database's place (without the old -wal and -shm files), start.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx

from app.simulate.crowd import crowd
from app.simulate.server import REPO_ROOT
from tests.load.stored import read_stored

PARTICIPANTS = 20
BACKUPS_DURING_THE_CROWD = 3
ADMIN = ("admin", "load-test-password")


def run_backup(database_url: str, out: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "STUDY_DATABASE_URL": database_url}
    return subprocess.run(
        [sys.executable, "-m", "app", "backup", "--out", str(out)],
        cwd=REPO_ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def participants_in(path: Path) -> int:
    with sqlite3.connect(path) as connection:
        assert connection.execute("PRAGMA integrity_check").fetchone() == ("ok",)
        assert connection.execute("PRAGMA foreign_key_check").fetchall() == []
        return int(connection.execute("SELECT count(*) FROM participants").fetchone()[0])


def test_backups_while_participants_work_and_a_restore(tmp_path: Path, server_factory) -> None:  # type: ignore[no-untyped-def]
    from app.core.migrate import upgrade_to_head

    live = tmp_path / "live" / "study.db"
    live.parent.mkdir()
    url = f"sqlite:///{live}"
    upgrade_to_head(url)
    server = server_factory(url)
    server.start()
    done: dict[str, object] = {}
    walkers = threading.Thread(
        target=lambda: done.update(
            result=crowd(
                server.base_url,
                PARTICIPANTS,
                url_params=lambda i: {"participant_label": f"backup-{i}"},
            )
        )
    )
    walkers.start()
    counts = []
    for n in range(BACKUPS_DURING_THE_CROWD):
        time.sleep(1.5)
        out = tmp_path / f"during-{n}.db"
        result = run_backup(url, out)
        assert result.returncode == 0, result.stderr
        assert "integrity check ok" in result.stdout
        counts.append(participants_in(out))
    assert walkers.is_alive(), "the backups should run while participants work"
    walkers.join(timeout=300)
    _runs, report = done["result"]  # type: ignore[misc]
    assert report.finished == PARTICIPANTS and report.status_5xx == 0 and report.errors == ()
    assert counts == sorted(counts) and counts[-1] <= PARTICIPANTS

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
