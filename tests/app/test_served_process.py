"""What a real `python -m app serve` process does with logs, files, restarts and a second
server: the security and privacy properties that only hold (or fail) in a process."""

from __future__ import annotations

import asyncio
import os
import re
import stat
from collections.abc import Callable, Iterator
from pathlib import Path
from urllib.parse import urlencode

import httpx
import pytest

from app.core.auth import COOKIE_NAME
from app.core.migrate import upgrade_to_head
from app.simulate import viewer_client
from app.simulate.server import ServerProcess
from tests.app.admin_session import csrf_token, sign_in, signed_link
from tests.conftest import ADMIN_PASSWORD, SMALL_STUDY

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
        **extra,
    }


@pytest.fixture
def serve(tmp_path: Path, mesh_cache: Path) -> Iterator[Callable[..., ServerProcess]]:
    """Starts `python -m app serve` processes on a migrated SQLite file; stops them after."""
    database = tmp_path / "study.db"
    upgrade_to_head(f"sqlite:///{database}")
    made: list[ServerProcess] = []

    def start(log_name: str = "server.log", **extra: str) -> ServerProcess:
        server = ServerProcess(
            server_env(f"sqlite:///{database}", mesh_cache, **extra),
            log_path=tmp_path / log_name,
        )
        made.append(server)
        server.start()
        return server

    yield start
    for server in made:
        server.stop()


def _viewer_scene(url: str) -> None:
    async def scenario() -> None:
        ws = await viewer_client.open_viewer(url)
        await ws.receive_until(viewer_client.is_message("FrameMessage"), timeout_s=60)
        await ws.close()

    asyncio.run(scenario())


@pytest.mark.parametrize("access_log", ["false", "true"])
def test_no_token_and_no_client_address_in_the_server_log(
    serve: Callable[..., ServerProcess], tmp_path: Path, access_log: str
) -> None:
    server = serve(STUDY_ACCESS_LOG=access_log, STUDY_REQUIRE_VIEWER="false")
    with httpx.Client(base_url=server.base_url, timeout=30) as http:
        started = http.post("/start?PROLIFIC_PID=log-test", follow_redirects=False)
        token = started.headers["location"].rsplit("/", 1)[1]
        assert http.get(f"/study/{token}").status_code == 200
        assert http.get(f"/api/participants/{token}").status_code == 200
        step = http.get(f"/api/participants/{token}").json()["step"]["index"]
        http.post(
            f"/api/participants/{token}/answers", json={"step": step, "value": {"agree": True}}
        )
        assert http.get(f"/viewer/{token}").status_code == 200
        assert http.get("/api/participants/not-a-token-but-long-enough").status_code == 404
    _viewer_scene(f"{server.base_url.replace('http', 'ws', 1)}/viewer/{token}")
    server.stop()
    log = (tmp_path / "server.log").read_text()
    assert "WebSocket /viewer/#" in log  # the websocket line is there, with a hash
    if access_log == "true":
        assert "GET /study/#" in log
    assert token not in log and "log-test" not in log
    assert not CLIENT_ADDRESS.search(log), CLIENT_ADDRESS.search(log)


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


def test_an_erasure_leaves_no_copy_in_the_database_files(
    serve: Callable[..., ServerProcess], tmp_path: Path
) -> None:
    server = serve(STUDY_VIEWER_ENABLED="false", STUDY_REQUIRE_VIEWER="false")
    with httpx.Client(base_url=server.base_url, timeout=30) as http:
        token = _walk_to_first_play(http, "PROLIFIC_PID=erase-me-5f1e2d3c")
        other = _walk_to_first_play(http, "PROLIFIC_PID=keep-me-9a8b7c6d")
        files = [tmp_path / "study.db", tmp_path / "study.db-wal"]
        assert any(token.encode() in path.read_bytes() for path in files if path.exists())
        erased = http.delete(f"/api/admin/participants/{token}", auth=ADMIN)
        assert erased.status_code == 200, erased.text
        for path in files:
            data = path.read_bytes() if path.exists() else b""
            assert token.encode() not in data, path.name
            assert b"erase-me-5f1e2d3c" not in data, path.name
        assert other.encode() in (tmp_path / "study.db").read_bytes()  # the others stay
        assert http.get(f"/api/participants/{other}").status_code == 200
        # Delete simulated leaves nothing of them either.
        link = urlencode(signed_link(http, "simulated"))
        simulated = [_walk_to_first_play(http, link) for _ in range(2)]
        deleted = http.delete("/api/admin/participants", params={"kind": "simulated"}, auth=ADMIN)
        assert deleted.status_code == 200 and deleted.json()["deleted"] == 2
        for path in files:
            data = path.read_bytes() if path.exists() else b""
            assert not any(token.encode() in data for token in simulated), path.name


def test_a_second_server_on_the_same_sqlite_file_exits_at_once(
    serve: Callable[..., ServerProcess], tmp_path: Path
) -> None:
    first = serve(STUDY_VIEWER_ENABLED="false")
    with pytest.raises(RuntimeError, match="exited with 2 while starting"):
        serve("second.log", STUDY_VIEWER_ENABLED="false")
    log = (tmp_path / "second.log").read_text()
    assert "error: another server (process " in log and "is already serving" in log
    assert "one process per SQLite file" in log
    assert "Database migrated" not in log  # it stopped before touching anything
    assert httpx.get(f"{first.base_url}/healthz").status_code == 200  # the first serves on
    first.kill()  # SIGKILL: the operating system releases the lock...
    again = serve("again.log", STUDY_VIEWER_ENABLED="false")  # ...so a restart is not blocked
    assert httpx.get(f"{again.base_url}/healthz").status_code == 200


def test_a_sign_out_holds_after_a_restart(serve: Callable[..., ServerProcess]) -> None:
    keyed = {"STUDY_SECRET_KEY": "a-key-shared-by-the-processes", "STUDY_VIEWER_ENABLED": "false"}
    server = serve(**keyed)
    with httpx.Client(base_url=server.base_url, timeout=30) as http:
        assert sign_in(http).status_code == 303
        cookie = http.cookies[COOKIE_NAME]
        kept = httpx.Client(base_url=server.base_url, cookies={COOKIE_NAME: cookie})
        assert kept.get("/admin").status_code == 200
        out = http.post("/admin/logout", data={"csrf_token": csrf_token(http)})
        assert out.status_code in (200, 303)
    server.kill()
    server.start()  # a new process with the same key: the signed-out cookie stays refused
    refused = kept.get("/admin", follow_redirects=False)
    assert refused.status_code == 303 and refused.headers["location"].startswith("/admin/login")
    kept.close()


def test_a_generated_password_is_private_and_printed_once(tmp_path: Path, mesh_cache: Path) -> None:
    database = tmp_path / "study.db"
    upgrade_to_head(f"sqlite:///{database}")
    env = server_env(f"sqlite:///{database}", mesh_cache, STUDY_VIEWER_ENABLED="false")
    del env["STUDY_ADMIN_PASSWORD"]
    assert "STUDY_ADMIN_PASSWORD" not in os.environ
    logs = []
    for start in range(2):
        log = tmp_path / f"start-{start}.log"
        server = ServerProcess(env, log_path=log, cwd=tmp_path)
        server.start()
        server.stop()
        logs.append(log.read_text())
    kept = tmp_path / "data" / "admin-password"
    password = kept.read_text().strip()
    assert stat.S_IMODE(kept.stat().st_mode) == 0o600
    assert sorted(p.name for p in kept.parent.iterdir()) == ["admin-password"]  # no draft left
    assert password in logs[0] and "generated now" in logs[0]
    assert password not in logs[1] and "kept in data/admin-password" in logs[1]


def _wrong_passwords(base_url: str, forwarded: bool) -> list[int]:
    """Six wrong Basic passwords, each 'from' another address if `forwarded`."""
    statuses = []
    for i in range(6):
        headers = {"X-Forwarded-For": f"198.51.100.{i}"} if forwarded else {}
        response = httpx.get(
            f"{base_url}/api/admin/participants", auth=("admin", f"guess-{i}"), headers=headers
        )
        statuses.append(response.status_code)
    return statuses


def test_x_forwarded_for_counts_only_from_a_trusted_proxy(
    serve: Callable[..., ServerProcess],
) -> None:
    default = serve("default.log", STUDY_VIEWER_ENABLED="false")
    # Rotating the header from localhost does not escape the limit: it is not believed.
    assert _wrong_passwords(default.base_url, forwarded=True)[-1] == 429
    default.stop()
    behind = serve("behind.log", STUDY_VIEWER_ENABLED="false", STUDY_TRUSTED_PROXIES="127.0.0.1")
    # Behind a trusted proxy each forwarded address is a client of its own.
    assert _wrong_passwords(behind.base_url, forwarded=True) == [401] * 6
    assert _wrong_passwords(behind.base_url, forwarded=False)[-1] == 429
