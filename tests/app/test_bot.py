"""The scripted participant walks the whole trial through the HTTP API, live and in-process."""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import pytest
from fastapi.testclient import TestClient

from app.core.config import Settings
from tests.app.bot import walk
from tests.conftest import ADMIN_PASSWORD, serve_in_thread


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


@pytest.fixture
def live_server(settings: Settings) -> Iterator[str]:
    with serve_in_thread(settings) as address:
        yield f"http://{address}"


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
