"""A scripted participant: walks a whole study through the HTTP API like the page does.

At every step it first sends submissions that must be rejected (and checks that nothing
changed), then the right one, and once a retry of it (which must be stored once).
"""

from __future__ import annotations

import secrets
import time
from dataclasses import dataclass, field
from typing import Any

import httpx

POLL_S = 0.02
PLAY_TIMEOUT_S = 60.0


@dataclass
class BotRun:
    token: str
    rankings: list[dict[str, Any]] = field(default_factory=list)
    answers: list[dict[str, Any]] = field(default_factory=list)
    rejected: list[tuple[int, str]] = field(default_factory=list)
    steps: int = 0


def _state(http: httpx.Client, token: str) -> dict[str, Any]:
    response = http.get(f"/api/participants/{token}")
    response.raise_for_status()
    return response.json()


def _expect_rejected(
    http: httpx.Client, run: BotRun, path: str, body: dict[str, Any], status: int
) -> None:
    before = _state(http, run.token)
    response = http.post(f"/api/participants/{run.token}/{path}", json=body)
    assert response.status_code == status, (body, response.status_code, response.text)
    detail = response.json()["detail"]
    assert detail, "a rejection must say why"
    run.rejected.append((status, str(detail)))
    assert _state(http, run.token)["step"] == before["step"], "a rejected submission moved on"


def _answer_for(question: dict[str, Any]) -> Any:
    if question["kind"] == "number":
        return question["min"] if question["min"] is not None else 1
    if question["kind"] == "choice":
        return question["options"][0]
    return "It could slow down near the object it wants."


def _bad_answer_for(question: dict[str, Any]) -> Any:
    if question["kind"] == "number":
        return (question["max"] or 0) + 1000
    if question["kind"] == "choice":
        return "not an option"
    return "x" * (question["max_length"] + 1)


def _submit(http: httpx.Client, run: BotRun, path: str, body: dict[str, Any]) -> None:
    key = secrets.token_hex(8)
    response = http.post(
        f"/api/participants/{run.token}/{path}", json={**body, "idempotency_key": key}
    )
    assert response.status_code == 201, response.text
    retry = http.post(
        f"/api/participants/{run.token}/{path}", json={**body, "idempotency_key": key}
    )
    assert retry.status_code == 200 and retry.json() == response.json(), retry.text
    (run.rankings if path == "rankings" else run.answers).append(response.json())


def walk(
    http: httpx.Client, *, url_params: dict[str, str] | None = None, decline: bool = False
) -> BotRun:
    """Enrol, then answer every step until done (or decline consent)."""
    response = http.post("/api/participants", json={"url_params": url_params or {}})
    assert response.status_code in (200, 201), response.text
    run = BotRun(token=response.json()["token"])
    other = http.post("/api/participants", json={}).json()["token"]  # a second participant
    while True:
        state = _state(http, run.token)
        step = state["step"]
        run.steps += 1
        if step["kind"] in ("done", "declined"):
            assert state["page"]["code"]
            return run
        index = step["index"]
        # Out of order: the next step, and another participant's token on this step's answer.
        _expect_rejected(http, run, "answers", {"step": index + 1, "value": {}}, 409)
        if index > 0:
            _expect_rejected(http, run, "answers", {"step": index - 1, "value": {"x": 1}}, 409)
        if step["kind"] == "consent":
            _expect_rejected(http, run, "answers", {"step": index, "value": {"agree": "yes"}}, 422)
            _submit(http, run, "answers", {"step": index, "value": {"agree": not decline}})
        elif step["kind"] == "check":
            small = {"webgl": True, "width": 320, "height": 480}
            _expect_rejected(http, run, "answers", {"step": index, "value": small}, 422)
            no_gl = {"webgl": False, "width": 1400, "height": 900}
            _expect_rejected(http, run, "answers", {"step": index, "value": no_gl}, 422)
            value = {"webgl": True, "width": 1400, "height": 900}
            _submit(http, run, "answers", {"step": index, "value": value})
        elif step["kind"] == "instructions":
            _submit(http, run, "answers", {"step": index, "value": {}})
        elif step["kind"] in ("question", "demographics"):
            questions = state["page"]["questions"]
            bad = {q["id"]: _bad_answer_for(q) for q in questions}
            _expect_rejected(http, run, "answers", {"step": index, "value": bad}, 422)
            good = {q["id"]: _answer_for(q) for q in questions}
            if step["kind"] == "demographics":
                good[questions[0]["id"]] = "Prefer not to say"
            _submit(http, run, "answers", {"step": index, "value": good})
        elif step["kind"] == "play":
            _expect_rejected(http, run, "answers", {"step": index, "value": {}}, 422)
            body = {"trial": step["trial"], "section": step["section"]}
            response = http.post(f"/api/participants/{run.token}/play", json=body)
            assert response.status_code == 202, response.text
            deadline = time.monotonic() + PLAY_TIMEOUT_S
            while _state(http, run.token)["step"] == step:
                assert time.monotonic() < deadline, "section never finished playing"
                time.sleep(POLL_S)
        else:  # rank
            ids = [obj["id"] for obj in state["trial"]["objects"]]
            size = state["ranking_size"]
            base = {"trial": step["trial"], "section": step["section"]}
            path = "rankings"
            _expect_rejected(http, run, path, {**base, "ranking": [ids[0]] * size}, 422)
            _expect_rejected(http, run, path, {**base, "ranking": ids[: size - 1]}, 422)
            _expect_rejected(http, run, path, {**base, "ranking": [*ids[: size - 1], 999]}, 422)
            _expect_rejected(http, run, path, {**base, "ranking": ["one", *ids[1:size]]}, 422)
            later = {**base, "section": step["section"] + 1, "ranking": ids[:size]}
            _expect_rejected(http, run, path, later, 409)
            wrong_token = http.post(
                f"/api/participants/not-a-token/{path}", json={**base, "ranking": ids[:size]}
            )
            assert wrong_token.status_code == 404
            before_other = _state(http, other)["step"]
            assert (
                http.post(
                    f"/api/participants/{other}/{path}", json={**base, "ranking": ids[:size]}
                ).status_code
                == 409
            )
            assert _state(http, other)["step"] == before_other
            _submit(http, run, path, {**base, "ranking": list(reversed(ids))[:size]})
