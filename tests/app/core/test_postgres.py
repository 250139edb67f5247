"""The migrations and a scripted participant on PostgreSQL (set STUDY_TEST_POSTGRES_URL).

`.ci/run` starts a local PostgreSQL and sets the variable; elsewhere the test is skipped.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from alembic import command
from fastapi.testclient import TestClient
from sqlalchemy import create_engine, text

from app.core.config import Settings
from app.core.migrate import alembic_config, upgrade_to_head
from app.main import create_app
from tests.support.bot import walk
from tests.support.databases import ON_POSTGRESQL, POSTGRES_URL
from tests.support.paths import SMALL_STUDY
from tests.support.settings import ADMIN_PASSWORD

pytestmark = [
    pytest.mark.skipif(not POSTGRES_URL, reason="STUDY_TEST_POSTGRES_URL is not set"),
    ON_POSTGRESQL,
]


def fresh_settings(tmp_path: Path) -> Settings:
    """The small study on an emptied, migrated PostgreSQL database (no 3D server)."""
    assert POSTGRES_URL is not None
    command.downgrade(alembic_config(POSTGRES_URL), "base")
    upgrade_to_head(POSTGRES_URL)
    return Settings(
        definition=SMALL_STUDY,
        database_url=POSTGRES_URL,
        admin_password=ADMIN_PASSWORD,
        viewer_enabled=False,
        require_viewer=False,
        playback_speed=50.0,
        cache_dir=tmp_path / "cache",
    )


def test_bot_walks_the_trial_on_postgresql(tmp_path: Path) -> None:
    settings = fresh_settings(tmp_path)
    with TestClient(create_app(settings)) as client:
        run = walk(client, url_params={"PROLIFIC_PID": "pg"})
        assert len(run.rankings) == 4 and len(run.answers) == 5
        again = client.post("/api/participants", json={"url_params": {"PROLIFIC_PID": "pg"}})
        assert again.status_code == 200 and again.json()["token"] == run.token
    engine = create_engine(POSTGRES_URL)
    with engine.connect() as connection:
        stored = connection.execute(text("SELECT ranking FROM rankings ORDER BY id")).all()
        tz = connection.execute(text("SELECT submitted_at FROM rankings LIMIT 1")).scalar_one()
    engine.dispose()
    assert [row[0] for row in stored] == [r["ranking"] for r in run.rankings]
    assert tz.tzinfo is not None


def test_the_dashboard_and_the_exports_on_postgresql(tmp_path: Path) -> None:
    """The experimenter's queries use backend-specific SQL (durations, JSON as text)."""
    from tests.support.admin_session import sign_in

    settings = fresh_settings(tmp_path)
    from app.experimenter.export import write_export

    auth = ("admin", ADMIN_PASSWORD)
    with TestClient(create_app(settings)) as client:
        done = walk(client, url_params={"PROLIFIC_PID": "pg1"})
        walk(client, decline=True)
        excluded = client.post(
            f"/api/admin/participants/{done.token}/exclude", json={"reason": "test"}, auth=auth
        )
        assert excluded.status_code == 204
        summary = client.get("/api/admin/overview", auth=auth).json()
        live = next(f for f in summary["funnels"] if f["kind"] == "live")
        assert (live["excluded"], live["declined"]) == (1, 1)
        sign_in(client)
        for path in (
            "/admin",
            "/admin/participants?sort=duration&order=desc",
            "/admin/participants?activity=online&search=pg1",
            f"/admin/participants/{done.token}",
            "/admin/study",
            "/admin/analysis?excluded=1&models=1",
            "/admin/downloads",
            "/admin/downloads?excluded=1&incomplete=1",
            "/admin/participants?search=P00001",
        ):
            assert client.get(path).status_code == 200, path
        state = client.app.state.services  # type: ignore[attr-defined]
        report = write_export(state.db, state.runtime, tmp_path / "out")
        assert report.participants == 4 and report.rows["responses.csv"] == 4
        client.cookies.clear()  # a script: HTTP Basic, no session (which would need CSRF)
        erased = client.delete(f"/api/admin/participants/{done.token}", auth=auth)
        assert erased.status_code == 200 and erased.json()["rows"]["participants"] == 1
