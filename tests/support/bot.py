"""A strict scripted participant: walks a whole study through the HTTP API like the page does.

At every step it first sends submissions that must be rejected (and checks that nothing
changed), then the right one, and once a retry of it (which must be stored once). Any
behaviour of the server that differs raises `Misbehaved` (an AssertionError, so a test shows
it as a failed check).

Synchronous, one request at a time, over any httpx-style client: FastAPI's TestClient (in
process) or an `httpx.Client` on a live server. Shared by the tests; crowds and the command
line use the asynchronous `app.simulate.walker` instead.
"""

from __future__ import annotations

import secrets
import time
from dataclasses import dataclass, field
from typing import Any, Protocol

from app.simulate.walker import SCREEN, answer_for
from app.vocabulary import StepKind

POLL_S = 0.02
PLAY_TIMEOUT_S = 60.0
# What the steps before the first section need (the walk below covers them fully).
ANSWERS_BEFORE_PLAY: dict[str, dict[str, Any]] = {
    StepKind.CONSENT: {"agree": True},
    StepKind.CHECK: dict(SCREEN),
    StepKind.INSTRUCTIONS: {},
}


class Response(Protocol):
    """What the bot reads of a response (httpx.Response has it)."""

    @property
    def status_code(self) -> int: ...

    @property
    def text(self) -> str: ...

    def json(self) -> Any: ...


class Client(Protocol):
    """What the bot needs of an HTTP client (httpx.Client and FastAPI's TestClient have it)."""

    def get(self, url: str) -> Response: ...

    def post(self, url: str, *, json: Any = None) -> Response: ...


class Misbehaved(AssertionError):
    """The server answered differently from what the study's rules say."""


@dataclass
class BotRun:
    """What the bot did: the stored rankings and answers, and every rejection's message."""

    token: str
    rankings: list[dict[str, Any]] = field(default_factory=list)
    answers: list[dict[str, Any]] = field(default_factory=list)
    rejected: list[tuple[int, str]] = field(default_factory=list)
    steps: int = 0


def _require(ok: bool, what: str) -> None:
    if not ok:
        raise Misbehaved(what)


def _state(http: Client, token: str) -> dict[str, Any]:
    response = http.get(f"/api/participants/{token}")
    _require(response.status_code == 200, f"state: {response.status_code} {response.text[:300]}")
    return response.json()


def _expect_rejected(
    http: Client, run: BotRun, path: str, body: dict[str, Any], status: int
) -> None:
    before = _state(http, run.token)
    response = http.post(f"/api/participants/{run.token}/{path}", json=body)
    _require(
        response.status_code == status,
        f"{path} {body}: expected {status}, got {response.status_code}: {response.text[:300]}",
    )
    detail = response.json()["detail"]
    _require(bool(detail), "a rejection must say why")
    run.rejected.append((status, str(detail)))
    _require(_state(http, run.token)["step"] == before["step"], "a rejected submission moved on")


def _bad_answer_for(question: dict[str, Any]) -> Any:
    if question["kind"] == "number":
        return (question["max"] or 0) + 1000
    if question["kind"] == "choice":
        return "not an option"
    return "x" * (question["max_length"] + 1)


def _submit(http: Client, run: BotRun, path: str, body: dict[str, Any]) -> None:
    key = secrets.token_hex(8)
    url = f"/api/participants/{run.token}/{path}"
    response = http.post(url, json={**body, "idempotency_key": key})
    _require(response.status_code == 201, f"{path}: {response.status_code} {response.text[:300]}")
    retry = http.post(url, json={**body, "idempotency_key": key})
    _require(
        retry.status_code == 200 and retry.json() == response.json(),
        f"a retried {path} was not answered with the stored row: {retry.text[:300]}",
    )
    (run.rankings if path == "rankings" else run.answers).append(response.json())


def advance_to_first_play(http: Client, token: str) -> dict[str, Any]:
    """Answer consent, the screen check and the instructions; returns the play step."""
    while (step := _state(http, token)["step"])["kind"] != StepKind.PLAY:
        _require(step["kind"] in ANSWERS_BEFORE_PLAY, f"no play step before {step['kind']}")
        body = {"step": step["index"], "value": ANSWERS_BEFORE_PLAY[step["kind"]]}
        answer = http.post(f"/api/participants/{token}/answers", json=body)
        _require(answer.status_code == 201, f"answer: {answer.status_code} {answer.text[:300]}")
    return step


def walk(
    http: Client, *, url_params: dict[str, str] | None = None, decline: bool = False
) -> BotRun:
    """Enrol, then answer every step until done (or decline consent)."""
    response = http.post("/api/participants", json={"url_params": url_params or {}})
    _require(response.status_code in (200, 201), f"enrol: {response.text[:300]}")
    run = BotRun(token=response.json()["token"])
    other = http.post("/api/participants", json={}).json()["token"]  # a second participant
    while True:
        state = _state(http, run.token)
        step = state["step"]
        run.steps += 1
        if step["kind"] in (StepKind.DONE, StepKind.DECLINED):
            _require(bool(state["page"]["code"]), "the last page has no completion code")
            return run
        index = step["index"]
        # Out of order: the next step, and another participant's token on this step's answer.
        _expect_rejected(http, run, "answers", {"step": index + 1, "value": {}}, 409)
        if index > 0:
            _expect_rejected(http, run, "answers", {"step": index - 1, "value": {"x": 1}}, 409)
        if step["kind"] == StepKind.CONSENT:
            _expect_rejected(http, run, "answers", {"step": index, "value": {"agree": "yes"}}, 422)
            _submit(http, run, "answers", {"step": index, "value": {"agree": not decline}})
        elif step["kind"] == StepKind.CHECK:
            small = {**SCREEN, "width": 320, "height": 480}
            _expect_rejected(http, run, "answers", {"step": index, "value": small}, 422)
            no_gl = {**SCREEN, "webgl": False}
            _expect_rejected(http, run, "answers", {"step": index, "value": no_gl}, 422)
            _submit(http, run, "answers", {"step": index, "value": dict(SCREEN)})
        elif step["kind"] == StepKind.INSTRUCTIONS:
            _submit(http, run, "answers", {"step": index, "value": {}})
        elif step["kind"] in (StepKind.QUESTION, StepKind.DEMOGRAPHICS):
            questions = state["page"]["questions"]
            bad = {q["id"]: _bad_answer_for(q) for q in questions}
            _expect_rejected(http, run, "answers", {"step": index, "value": bad}, 422)
            good = {q["id"]: answer_for(q) for q in questions}
            if step["kind"] == StepKind.DEMOGRAPHICS:
                good[questions[0]["id"]] = "Prefer not to say"
            _submit(http, run, "answers", {"step": index, "value": good})
        elif step["kind"] == StepKind.PLAY:
            _play(http, run, step)
        else:  # rank
            _rank(http, run, state, other)


def _play(http: Client, run: BotRun, step: dict[str, Any]) -> None:
    _expect_rejected(http, run, "answers", {"step": step["index"], "value": {}}, 422)
    body = {"trial": step["trial"], "section": step["section"]}
    response = http.post(f"/api/participants/{run.token}/play", json=body)
    _require(response.status_code == 202, f"play: {response.status_code} {response.text[:300]}")
    deadline = time.monotonic() + PLAY_TIMEOUT_S
    while _state(http, run.token)["step"] == step:
        _require(time.monotonic() < deadline, "section never finished playing")
        time.sleep(POLL_S)


def _rank(http: Client, run: BotRun, state: dict[str, Any], other: str) -> None:
    step = state["step"]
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
    _require(wrong_token.status_code == 404, f"an unknown token got {wrong_token.status_code}")
    before_other = _state(http, other)["step"]
    others = http.post(f"/api/participants/{other}/{path}", json={**base, "ranking": ids[:size]})
    _require(others.status_code == 409, f"another's step took a ranking: {others.status_code}")
    _require(_state(http, other)["step"] == before_other, "another participant moved on")
    _submit(http, run, path, {**base, "ranking": list(reversed(ids))[:size]})
