"""What a real `python -m app serve` process does with logs, files, restarts and a second
server: the security and privacy properties that only hold (or fail) in a process.

One server process serves the module (starting one costs seconds); the last test restarts it.
"""

from __future__ import annotations

import asyncio
import os
import re
import stat
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import urlencode

import httpx
import pytest

from app.__main__ import _admin_password, uvicorn_options
from app.core.auth import COOKIE_NAME
from app.core.config import Settings
from app.core.migrate import upgrade_to_head
from app.simulate.server import ServerProcess
from tests.support import viewer_client
from tests.support.admin_session import csrf_token, sign_in, signed_link
from tests.support.paths import SMALL_STUDY
from tests.support.settings import ADMIN_PASSWORD

pytestmark = pytest.mark.slow

ADMIN = ("admin", ADMIN_PASSWORD)
SCREEN = {"webgl": True, "width": 1400, "height": 900}
# uvicorn's client address prefix ("127.0.0.1:54321 - "), as its websocket and access lines had.
CLIENT_ADDRESS = re.compile(r"\d+\.\d+\.\d+\.\d+:\d+ - ")


def server_env(database_url: str, cache_dir: Path, **extra: str) -> dict[str, str]:
    return {
        "STUDY_DATABASE_URL": database_url,
        "STUDY_DEFINITION": str(SMALL_STUDY),
        "STUDY_CACHE_DIR": str(cache_dir),
        "STUDY_ADMIN_PASSWORD": ADMIN_PASSWORD,
        "STUDY_PLAYBACK_SPEED": "50",
        "STUDY_ENROL_RATE_PER_MINUTE": "0",
        "PYTHONUNBUFFERED": "1",  # the log file holds every line as soon as it is written
        **extra,
    }


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("served")
    upgrade_to_head(f"sqlite:///{path / 'study.db'}")
    return path


@pytest.fixture(scope="module")
def server(folder: Path, plan_cache: Path) -> Iterator[ServerProcess]:
    """The module's server: access log on, 3D views on (not required), a shared secret key."""
    process = ServerProcess(
        server_env(
            f"sqlite:///{folder / 'study.db'}",
            plan_cache,
            STUDY_ACCESS_LOG="true",
            STUDY_REQUIRE_VIEWER="false",
            STUDY_SECRET_KEY="a-key-shared-by-the-processes",
        ),
        log_path=folder / "server.log",
    )
    process.start()
    yield process
    process.stop()


def _walk_to_first_play(http: httpx.Client, params: str) -> str:
    """A new participant (the link's parameters) past consent, check and instructions."""
    started = http.post(f"/start?{params}", follow_redirects=False)
    token = started.headers["location"].rsplit("/", 1)[1]
    for value in ({"agree": True}, SCREEN, {}):
        step = http.get(f"/api/participants/{token}").json()["step"]["index"]
        answered = http.post(
            f"/api/participants/{token}/answers", json={"step": step, "value": value}
        )
        assert answered.status_code == 201, answered.text
    return token


def _viewer_scene(url: str) -> None:
    async def scenario() -> None:
        ws = await viewer_client.open_viewer(url)
        await ws.receive_until(viewer_client.is_message("FrameMessage"), timeout_s=60)
        await ws.close()

    asyncio.run(scenario())


def test_no_token_and_no_client_address_in_the_server_log(
    server: ServerProcess, folder: Path
) -> None:
    with httpx.Client(base_url=server.base_url, timeout=30) as http:
        token = _walk_to_first_play(http, "PROLIFIC_PID=log-test")
        assert http.get(f"/study/{token}").status_code == 200
        assert http.get(f"/viewer/{token}").status_code == 200
        assert http.get("/api/participants/not-a-token-but-long-enough").status_code == 404
        _viewer_scene(f"{server.base_url.replace('http', 'ws', 1)}/viewer/{token}")
        # A line logged after the view's: the log holds everything before it.
        assert http.get("/healthz?last=1").status_code == 200
    log = (folder / "server.log").read_text()
    assert '"GET /healthz?… HTTP/1.1" 200' in log
    assert "WebSocket /viewer/#" in log and "GET /study/#" in log  # the lines, with a hash
    assert token not in log and "log-test" not in log
    assert not CLIENT_ADDRESS.search(log), CLIENT_ADDRESS.search(log)


def test_an_erasure_leaves_no_copy_in_the_database_files(
    server: ServerProcess, folder: Path
) -> None:
    with httpx.Client(base_url=server.base_url, timeout=30) as http:
        token = _walk_to_first_play(http, "PROLIFIC_PID=erase-me-5f1e2d3c")
        other = _walk_to_first_play(http, "PROLIFIC_PID=keep-me-9a8b7c6d")
        files = [folder / "study.db", folder / "study.db-wal"]
        assert any(token.encode() in path.read_bytes() for path in files if path.exists())
        erased = http.delete(f"/api/admin/participants/{token}", auth=ADMIN)
        assert erased.status_code == 200, erased.text
        for path in files:
            data = path.read_bytes() if path.exists() else b""
            assert token.encode() not in data, path.name
            assert b"erase-me-5f1e2d3c" not in data, path.name
        assert other.encode() in (folder / "study.db").read_bytes()  # the others stay
        assert http.get(f"/api/participants/{other}").status_code == 200
        # Delete simulated leaves nothing of them either.
        link = urlencode(signed_link(http, "simulated"))
        simulated = [_walk_to_first_play(http, link) for _ in range(2)]
        deleted = http.delete("/api/admin/participants", params={"kind": "simulated"}, auth=ADMIN)
        assert deleted.status_code == 200 and deleted.json()["deleted"] == 2
        for path in files:
            data = path.read_bytes() if path.exists() else b""
            assert not any(token.encode() in data for token in simulated), path.name


def test_uvicorn_believes_forwarded_headers_only_from_the_trusted_proxies() -> None:
    assert uvicorn_options(Settings())["proxy_headers"] is False
    behind = uvicorn_options(Settings(trusted_proxies="127.0.0.1"))
    assert behind["proxy_headers"] is True and behind["forwarded_allow_ips"] == "127.0.0.1"
    older = uvicorn_options(Settings(forwarded_allow_ips="10.0.0.2"))
    assert older["forwarded_allow_ips"] == "10.0.0.2"  # the older name still works


def test_a_second_server_on_the_same_sqlite_file_exits_at_once(
    server: ServerProcess, folder: Path
) -> None:
    second = ServerProcess(dict(server.env), log_path=folder / "second.log")  # another port
    with pytest.raises(RuntimeError, match="exited with 2 while starting"):
        second.start()
    log = (folder / "second.log").read_text()
    assert "error: another server (process " in log and "is already serving" in log
    assert "one process per SQLite file" in log
    assert "Database migrated" not in log  # it stopped before touching anything
    assert httpx.get(f"{server.base_url}/healthz").status_code == 200  # the first serves on


def test_a_sign_out_holds_after_a_restart(server: ServerProcess) -> None:
    """(It restarts the module's server: the restart also shows that a SIGKILLed server's lock
    on the database does not block the next one.)"""
    with httpx.Client(base_url=server.base_url, timeout=30) as http:
        assert sign_in(http).status_code == 303
        cookie = http.cookies[COOKIE_NAME]
        with httpx.Client(base_url=server.base_url, cookies={COOKIE_NAME: cookie}) as kept:
            assert kept.get("/admin").status_code == 200
            http.post("/admin/logout", data={"csrf_token": csrf_token(http)})
            server.kill()
            server.start()  # a new process with the same key: the signed-out cookie stays refused
            refused = kept.get("/admin", follow_redirects=False)
    assert refused.status_code == 303 and refused.headers["location"].startswith("/admin/login")


def test_x_forwarded_for_is_not_believed_by_default(server: ServerProcess) -> None:
    """(After the sign-in test: it uses up localhost's wrong-password allowance.)"""
    statuses = []
    for i in range(6):  # "from" six addresses, all from localhost
        response = httpx.get(
            f"{server.base_url}/api/admin/participants",
            auth=("admin", f"guess-{i}"),
            headers={"X-Forwarded-For": f"198.51.100.{i}"},
        )
        statuses.append(response.status_code)
    assert statuses == [401] * 5 + [429]  # one client: rotating the header does not escape


def test_a_generated_password_is_private_and_shown_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)  # data/admin-password is relative to where serve runs
    monkeypatch.setattr(os, "umask", os.umask)  # (the test's umask stays as it is)
    made, first_note = _admin_password(Settings(admin_password=None))
    assert made.admin_password is not None
    password = made.admin_password.get_secret_value()
    kept = tmp_path / "data" / "admin-password"
    assert kept.read_text().strip() == password
    assert stat.S_IMODE(kept.stat().st_mode) == 0o600
    assert sorted(p.name for p in kept.parent.iterdir()) == ["admin-password"]  # no draft left
    again, second_note = _admin_password(Settings(admin_password=None))
    assert again.admin_password is not None
    assert again.admin_password.get_secret_value() == password
    assert password in first_note and "generated now" in first_note
    assert password not in second_note and "kept in data/admin-password" in second_note
