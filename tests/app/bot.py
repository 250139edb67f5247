"""A scripted participant: walks the study through the HTTP API like the page does.

At every rank step it first sends rankings that must be rejected and checks nothing changed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import httpx

POLL_S = 0.02
PLAY_TIMEOUT_S = 30.0


@dataclass
class BotRun:
    token: str
    rankings: list[dict[str, Any]] = field(default_factory=list)
    rejected: list[tuple[int, str]] = field(default_factory=list)


def _state(http: httpx.Client, token: str) -> dict[str, Any]:
    response = http.get(f"/api/participants/{token}")
    response.raise_for_status()
    return response.json()


def _expect_rejected(http: httpx.Client, run: BotRun, body: dict[str, Any], status: int) -> None:
    before = _state(http, run.token)
    response = http.post(f"/api/participants/{run.token}/rankings", json=body)
    assert response.status_code == status, (body, response.status_code, response.text)
    detail = response.json()["detail"]
    assert detail, "a rejection must say why"
    run.rejected.append((status, str(detail)))
    assert _state(http, run.token)["step"] == before["step"], "a rejected ranking changed the step"


def walk(http: httpx.Client, *, url_params: dict[str, str] | None = None) -> BotRun:
    """Enrol, then play and rank every step until done; returns what was stored and refused."""
    response = http.post("/api/participants", json={"url_params": url_params or {}})
    assert response.status_code == 201, response.text
    run = BotRun(token=response.json()["token"])
    while True:
        state = _state(http, run.token)
        step = state["step"]
        if step["kind"] == "done":
            assert state["completed"]
            return run
        if step["kind"] == "play":
            response = http.post(
                f"/api/participants/{run.token}/play",
                json={"trial": step["trial"], "section": step["section"]},
            )
            assert response.status_code == 202, response.text
            deadline = time.monotonic() + PLAY_TIMEOUT_S
            while _state(http, run.token)["step"] == step:
                assert time.monotonic() < deadline, "section never finished playing"
                time.sleep(POLL_S)
            continue
        ids = [obj["id"] for obj in state["trial"]["objects"]]
        base = {"trial": step["trial"], "section": step["section"]}
        _expect_rejected(http, run, {**base, "ranking": [ids[0]] * len(ids)}, 422)
        _expect_rejected(http, run, {**base, "ranking": ids[:-1]}, 422)
        _expect_rejected(http, run, {**base, "ranking": [*ids[:-1], 999]}, 422)
        _expect_rejected(http, run, {**base, "ranking": ["one", *ids[1:]]}, 422)
        _expect_rejected(http, run, {**base, "section": step["section"] + 1, "ranking": ids}, 409)
        ranking = list(reversed(ids))
        response = http.post(
            f"/api/participants/{run.token}/rankings", json={**base, "ranking": ranking}
        )
        assert response.status_code == 201, response.text
        run.rankings.append(response.json())
