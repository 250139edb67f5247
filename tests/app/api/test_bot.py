"""The scripted participant walks whole studies through the HTTP API, live and in-process."""

from __future__ import annotations

import time

import httpx
import pytest
from fastapi.testclient import TestClient

from app.core.config import Settings
from app.main import create_app
from tests.support.bot import walk
from tests.support.live import LiveServer
from tests.support.settings import ADMIN_PASSWORD

ADMIN = ("admin", ADMIN_PASSWORD)


def test_bot_walks_the_small_study_in_process(client: TestClient) -> None:
    run = walk(client, url_params={"PROLIFIC_PID": "abc"})
    assert [(r["trial"], r["section"]) for r in run.rankings] == [(0, 1), (0, 2), (1, 1), (1, 2)]
    assert [a["kind"] for a in run.answers] == [
        "consent",
        "check",
        "instructions",
        "question",
        "demographics",
    ]
    record = client.get("/api/admin/participants", auth=ADMIN).json()
    participant = next(p for p in record["participants"] if p["token"] == run.token)
    assert participant["status"] == "completed"
    assert participant["external_id"] == "PROLIFIC_PID:abc"
    assert [a["kind"] for a in participant["answers"]] == [a["kind"] for a in run.answers]
    for trial in participant["trials"]:
        assert [p["section"] for p in trial["plays"]] == [1, 2, 3]
        assert all(p["started_at"] and p["ended_at"] for p in trial["plays"])
        assert len(trial["rankings"]) == 2  # each stored once, retries included


def test_a_participant_who_declines_gets_the_decline_code(client: TestClient) -> None:
    run = walk(client, decline=True)
    state = client.get(f"/api/participants/{run.token}").json()
    assert state["status"] == "declined" and state["page"]["code"] == "TEST-DECLINED"
    assert run.rankings == []


def test_bot_walks_the_small_study_over_real_http(live_server: LiveServer) -> None:
    with httpx.Client(base_url=live_server(), timeout=10) as http:
        run = walk(http)
        assert len(run.rankings) == 4 and len(run.answers) == 5


@pytest.mark.usefixtures("runtime")  # the default study planned (once) before the app plans it
@pytest.mark.slow
def test_bot_walks_the_whole_default_study(settings: Settings) -> None:
    default = settings.model_copy(update={"definition": None})
    with TestClient(create_app(default)) as client:
        started = time.perf_counter()
        run = walk(client)
        seconds = time.perf_counter() - started
        assert len(run.rankings) == 31 * 2  # practice + 30 trials, rankings after sections 1, 2
        record = client.get("/api/admin/participants", auth=ADMIN).json()
        (participant,) = [p for p in record["participants"] if p["token"] == run.token]
        trials = participant["trials"]
        assert trials[0]["is_practice"] and not any(t["is_practice"] for t in trials[1:])
        blocks = [t["block"] for t in trials[1:]]
        assert participant["block_order"] == list(dict.fromkeys(blocks))  # grouped by block
        assert sorted({(t["block"], t["target_id"], t["planner"]) for t in trials[1:]}) == sorted(
            (t["block"], t["target_id"], t["planner"]) for t in trials[1:]
        )
        assert participant["status"] == "completed"
        print(f"a scripted participant took the whole default study in {seconds:.1f} s")
