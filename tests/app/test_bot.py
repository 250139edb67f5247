"""The scripted participant walks the whole trial through the HTTP API, live and in-process."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator

import httpx
import pytest
import uvicorn
from fastapi.testclient import TestClient

from app.core.config import Settings
from app.main import create_app
from tests.app.bot import walk
from tests.conftest import ADMIN_PASSWORD


def test_bot_walks_the_trial_in_process(client: TestClient) -> None:
    run = walk(client, url_params={"PROLIFIC_PID": "abc"})
    assert [r["section"] for r in run.rankings] == [1, 2]
    assert len(run.rejected) == 10
    record = client.get("/api/admin/participants", auth=("admin", ADMIN_PASSWORD)).json()
    (participant,) = record["participants"]
    assert participant["url_params"] == {"PROLIFIC_PID": "abc"}
    assert participant["completed_at"] is not None
    (trial,) = participant["trials"]
    assert [p["section"] for p in trial["plays"]] == [1, 2, 3]
    assert all(p["started_at"] and p["ended_at"] for p in trial["plays"])
    assert [r["ranking"] for r in trial["rankings"]] == [r["ranking"] for r in run.rankings]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def live_server(settings: Settings) -> Iterator[str]:
    port = _free_port()
    live = settings.model_copy(update={"port": port})
    server = uvicorn.Server(
        uvicorn.Config(create_app(live), host="127.0.0.1", port=port, log_level="warning")
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        assert time.monotonic() < deadline, "server did not start"
        time.sleep(0.05)
    yield f"http://127.0.0.1:{port}"
    server.should_exit = True
    thread.join(timeout=10)


def test_bot_walks_the_trial_over_real_http(live_server: str) -> None:
    with httpx.Client(base_url=live_server, timeout=10) as http:
        run = walk(http)
        assert len(run.rankings) == 2
        again = http.post(
            f"/api/participants/{run.token}/rankings",
            json={"trial": 0, "section": 1, "ranking": run.rankings[0]["ranking"]},
        )
        assert again.status_code == 200  # a retried identical submission is stored once
        assert again.json()["submitted_at"] == run.rankings[0]["submitted_at"]
