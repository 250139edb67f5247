"""Several server processes on one database: each names itself, knows its own plays, clears
only those at a restart, and takes over a section another process was playing."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from alembic import command
from fastapi.testclient import TestClient
from pydantic import ValidationError
from sqlalchemy import select

from app import crud
from app.core.config import Settings
from app.core.db import Database
from app.core.migrate import alembic_config, is_at_head
from app.main import create_app
from app.models import Event, SectionPlay, utcnow
from app.study.playback import PlaybackRecorder, recover_interrupted_plays
from app.viewer.hub import Milestone
from tests.support.databases import ON_POSTGRESQL, POSTGRES_URL
from tests.support.paths import REPO_ROOT
from tests.support.proxy import NGINX_CONFIG, ProxyUnavailable, render_site

SCREEN = {"webgl": True, "width": 1400, "height": 900}
FRACTIONS = (0.0, 0.3, 0.0, 0.3)


def _state(client: TestClient, token: str) -> dict:
    response = client.get(f"/api/participants/{token}")
    assert response.status_code == 200, response.text
    return response.json()


def _to_first_play(client: TestClient) -> str:
    token = client.post("/api/participants", json={"url_params": {}}).json()["token"]
    for value in ({"agree": True}, SCREEN, {}):
        step = _state(client, token)["step"]["index"]
        response = client.post(
            f"/api/participants/{token}/answers", json={"step": step, "value": value}
        )
        assert response.status_code == 201, response.text
    assert _state(client, token)["step"]["kind"] == "play"
    return token


def _plays(db: Database, token: str) -> list[tuple[int, str | None, object]]:
    with db.read() as session:
        participant = crud.get_participant_row(session, token=token)
        assert participant is not None
        trial = crud.get_trial(session, participant_id=participant.id, position=0)
        rows = session.execute(
            select(SectionPlay.id, SectionPlay.process, SectionPlay.ended_at).where(
                SectionPlay.trial_id == trial.id
            )
        )
        return [tuple(row) for row in rows]


def _events(db: Database, kind: str) -> list[dict]:
    with db.read() as session:
        return [e.detail for e in session.scalars(select(Event).where(Event.kind == kind))]


def _play_elsewhere(db: Database, token: str, process: str | None) -> int:
    """A play of trial 0, section 1 as another process would have stored it."""
    with db.write() as session:
        participant = crud.get_participant_row(session, token=token)
        assert participant is not None
        trial = crud.get_trial(session, participant_id=participant.id, position=0)
        return crud.create_play(
            session, trial_id=trial.id, section=1, fractions=FRACTIONS, process=process
        )


# -- the process's name ------------------------------------------------------------------------


def test_a_process_is_named_by_host_and_port_unless_named() -> None:
    default = Settings(port=8123).process
    assert default.endswith(":8123") and len(default) <= 64
    assert default.split(":")[0] in socket.gethostname()
    assert Settings(process_name=" app-1 ").process == "app-1"
    assert Settings(process_name="").process.endswith(":8000")  # empty: the default


@pytest.mark.parametrize("name", ["a b", "app/1", "-app", "x" * 65, "ü", "a\r\nX-Evil: 1"])
def test_a_process_name_that_cannot_be_a_header_is_refused(name: str) -> None:
    with pytest.raises(ValidationError, match="STUDY_PROCESS_NAME must be at most 64"):
        Settings(process_name=name)


def test_every_response_names_the_process_where_several_serve(settings: Settings) -> None:
    named = settings.model_copy(update={"process_name": "app-7"})
    with TestClient(create_app(named)) as client:
        assert client.get("/healthz").headers["x-study-process"] == "app-7"
        assert client.get("/api/participants/nope").headers["x-study-process"] == "app-7"
        enrolled = client.post("/api/participants", json={"url_params": {}})
        assert enrolled.headers["x-study-process"] == "app-7"
    with TestClient(create_app(settings)) as client:  # one process: nothing about the host
        assert "x-study-process" not in client.get("/healthz").headers
        assert "x-study-process" not in client.get("/api/participants/nope").headers


# -- restarts and takeovers ------------------------------------------------------------------------


def test_a_restart_clears_only_its_own_unfinished_plays(settings: Settings) -> None:
    """Another process's unfinished section is playing right now: a restart leaves it alone."""
    with TestClient(create_app(settings.model_copy(update={"process_name": "app-a"}))) as client:
        db = client.app.state.services.db  # type: ignore[attr-defined]
        mine, theirs, old = (_to_first_play(client) for _ in range(3))
        _play_elsewhere(db, mine, "app-a")
        _play_elsewhere(db, theirs, "app-b")
        _play_elsewhere(db, old, None)  # stored before plays named their process
        assert recover_interrupted_plays(db, process="app-a") == 2
        assert _plays(db, mine) == [] and _plays(db, old) == []
        assert [p[1] for p in _plays(db, theirs)] == ["app-b"]
        assert len(_events(db, "playback_interrupted")) == 2
        assert recover_interrupted_plays(db) == 1  # one process (no name): all of them
        assert _plays(db, theirs) == []


def test_a_section_another_process_was_playing_is_taken_over(settings: Settings) -> None:
    """The participant's requests come here now: the page may play the section again here,
    and what the other process still stores of its old play is ignored."""
    with TestClient(create_app(settings.model_copy(update={"process_name": "app-a"}))) as client:
        db = client.app.state.services.db  # type: ignore[attr-defined]
        token = _to_first_play(client)
        old_play = _play_elsewhere(db, token, "app-b")
        state = _state(client, token)
        assert state["playback"] == "idle"  # not ours: the page offers Play
        response = client.post(f"/api/participants/{token}/play", json={"trial": 0, "section": 1})
        assert response.status_code == 202, response.text
        ((play_id, process, _ended),) = _plays(db, token)
        assert process == "app-a"  # (SQLite may give it the old play's id)
        assert _events(db, "playback_interrupted") == [
            {"trial": 0, "section": 1, "reason": "moved to another process"}
        ]
        deadline = time.monotonic() + 20
        while _state(client, token)["step"]["kind"] == "play":
            assert time.monotonic() < deadline, "the section taken over never ended"
            time.sleep(0.02)
        assert _state(client, token)["step"] == {
            "index": 4,
            "kind": "rank",
            "trial": 0,
            "section": 1,
            "item": None,
        }
        # The other process's player stores its old play's milestones late: nothing changes.
        runtime = client.app.state.services.runtime  # type: ignore[attr-defined]
        before = _plays(db, token)
        late = PlaybackRecorder(db=db, runtime=runtime, process="app-b")
        for kind in ("started", "aborted", "ended"):
            assert late.record([Milestone(kind, token, old_play, utcnow())]) == {}  # type: ignore[arg-type]
        assert _plays(db, token) == before
        assert _state(client, token)["step"]["index"] == 4
        assert [e["section"] for e in _events(db, "playback_aborted")] == []


def test_a_section_this_process_plays_is_not_taken_over(settings: Settings) -> None:
    with TestClient(create_app(settings.model_copy(update={"process_name": "app-a"}))) as client:
        db = client.app.state.services.db  # type: ignore[attr-defined]
        token = _to_first_play(client)
        own = _play_elsewhere(db, token, "app-a")  # queued here (the player holds it)
        assert _state(client, token)["playback"] == "waiting_for_viewer"
        response = client.post(f"/api/participants/{token}/play", json={"trial": 0, "section": 1})
        assert response.status_code == 202  # a repeat: nothing new
        assert [p[0] for p in _plays(db, token)] == [own]
        assert _events(db, "playback_interrupted") == []


# -- migrations at once ------------------------------------------------------------------------


@ON_POSTGRESQL
@pytest.mark.slow
def test_processes_starting_at_once_migrate_one_after_the_other() -> None:
    """Three `serve`s on one empty PostgreSQL database: one migrates, the others wait for it
    and find it done. (Processes: Alembic's context is global, migrations in threads would
    share it.)"""
    if not POSTGRES_URL:
        pytest.skip("STUDY_TEST_POSTGRES_URL is not set")
    command.downgrade(alembic_config(POSTGRES_URL), "base")
    # Each says "ready" once past its imports and waits for the word to go: then all at once.
    script = (
        "import sys; from app.core.migrate import upgrade_to_head; "
        "print('ready', flush=True); sys.stdin.readline(); upgrade_to_head(sys.argv[1])"
    )
    processes = [
        subprocess.Popen(
            [sys.executable, "-c", script, POSTGRES_URL],
            cwd=REPO_ROOT,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
        )
        for _ in range(3)
    ]
    for process in processes:
        assert process.stdout is not None
        line = b""
        while line != b"ready\n":  # blocks until that one is ready (a warning may come first)
            line = process.stdout.readline()
            assert line, "a migrating process ended before it was ready"
    for process in processes:
        assert process.stdin is not None
        process.stdin.write(b"go\n")
        process.stdin.flush()
    outputs = [p.communicate(timeout=120)[0].decode(errors="replace") for p in processes]
    assert [p.returncode for p in processes] == [0, 0, 0], outputs
    assert is_at_head(POSTGRES_URL)


# -- the proxy's configuration -----------------------------------------------------------------


def test_the_proxy_config_is_rendered_for_local_processes(tmp_path: Path) -> None:
    site = render_site(["127.0.0.1:9001", "127.0.0.1:9002", "127.0.0.1:9003"], 9100)
    upstream = site[site.index("upstream study_app") :].split("}", 1)[0]
    servers = [
        line.split()[1] for line in upstream.splitlines() if line.strip().startswith("server ")
    ]
    assert servers == ["127.0.0.1:9001", "127.0.0.1:9002", "127.0.0.1:9003"]
    assert upstream.count("max_fails=0;") == 3  # the parameters stay
    assert "hash $study_sticky_key consistent;" in upstream
    assert "listen 127.0.0.1:9100;" in site and "listen 8080;" not in site
    broken = tmp_path / "broken.conf"
    broken.write_text("upstream other { server a:1; }\nserver { listen 8080; }\n")
    with pytest.raises(ProxyUnavailable, match="no `upstream study_app` block"):
        render_site(["127.0.0.1:1"], 9100, source=broken)


def test_the_compose_profile_matches_the_proxy_config() -> None:
    """`docker compose --profile scale`: the upstream's servers are its app services, each
    with a name of its own, one database, one signing key; nginx reads this very file."""
    yaml = pytest.importorskip("yaml")
    services = yaml.safe_load((REPO_ROOT / "docker-compose.yml").read_text())["services"]
    scaled = {name: s for name, s in services.items() if "scale" in s.get("profiles", ())}
    assert set(scaled) == {"postgres", "app-1", "app-2", "proxy"}
    apps = {name: s["environment"] for name, s in scaled.items() if name.startswith("app-")}
    upstream = NGINX_CONFIG.read_text().split("upstream study_app", 1)[1].split("}", 1)[0]
    servers = [
        line.split()[1] for line in upstream.splitlines() if line.strip().startswith("server ")
    ]
    assert servers == [f"{name}:8000" for name in apps]
    assert [env["STUDY_PROCESS_NAME"] for env in apps.values()] == list(apps)
    assert len({env["STUDY_SECRET_KEY"] for env in apps.values()}) == 1
    assert all("@postgres:5432/" in env["STUDY_DATABASE_URL"] for env in apps.values())
    proxy = scaled["proxy"]
    assert "./deploy/nginx-scale.conf:/etc/nginx/conf.d/default.conf:ro" in proxy["volumes"]
    assert proxy["ports"] == ["${STUDY_PORT:-8000}:8080"]  # the config's `listen 8080;`
    assert all("ports" not in scaled[name] for name in apps)  # only the proxy is public
