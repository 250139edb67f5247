"""A scripted participant that walks a study through the HTTP API as the participant page does.

It reads its state, answers the step it is on, presses Play and polls until the section has
played, ranks, and so on to the completion code. When the server holds a section until the
participant's 3D view is attached (STUDY_REQUIRE_VIEWER), it opens one as the page's iframe
does (`attach_viewer`, a scripted viser client that reads everything the server sends). Like
the page it retries a failed request (connection refused or dropped, a time-out, a 5xx or a
429) with the same body and the same idempotency key, with backoff or as long as the server's
Retry-After asks, so a server restart in the middle loses nothing: every submission the server
acknowledged is recorded in the run, to be checked against the database.

Shared by the load and crash tests, `bench/http.py` and the command line.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import random
import secrets
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import aiohttp

from app.vocabulary import PlaybackState, StepKind

# The page polls its state this often while a section plays or a ranking is made (study.js).
PAGE_POLL_S = 0.4
# Retries of a failed request: first wait, growth factor, longest wait (as the page).
RETRY_FIRST_S = 0.1
RETRY_FACTOR = 2.0
RETRY_MAX_S = 2.0
RETRY_STATUSES = frozenset({429, 500, 502, 503, 504})
SCREEN = {"webgl": True, "width": 1400, "height": 900}
# A section still waiting this long after Play is held for the participant's 3D view.
VIEWER_GRACE_S = 1.5

RankPolicy = Callable[[dict[str, Any], random.Random], list[int]]


def random_ranking(state: dict[str, Any], rng: random.Random) -> list[int]:
    """A uniformly random ranking of the trial's objects (a participant who guesses)."""
    ids = [obj["id"] for obj in state["trial"]["objects"]]
    return rng.sample(ids, state["ranking_size"])


@dataclass(frozen=True)
class RequestRecord:
    """One HTTP attempt: what it was, its status (0: no response) and how long it took."""

    kind: str  # enrol, state, play, ranking, answer
    status: int
    seconds: float


@dataclass
class ParticipantRun:
    """What one scripted participant did and what the server acknowledged."""

    token: str | None = None
    url_params: dict[str, str] = field(default_factory=dict)
    rankings: dict[tuple[int, int], list[int]] = field(default_factory=dict)  # (trial, section)
    answers: dict[int, dict[str, Any]] = field(default_factory=dict)  # step index -> stored value
    plays: int = 0
    requests: list[RequestRecord] = field(default_factory=list)
    finished: str | None = None  # "done" or "declined" once the completion page was reached
    error: str | None = None

    def count(self, predicate: Callable[[RequestRecord], bool]) -> int:
        return sum(1 for r in self.requests if predicate(r))


class GaveUp(Exception):
    """The server did not answer a request within the run's deadline."""


@dataclass(frozen=True)
class Reply:
    """A response: status and the JSON body (None when the body is not JSON)."""

    method: str
    path: str
    status: int
    body: Any
    text: str

    def json(self) -> Any:
        return self.body


def answer_for(question: dict[str, Any]) -> Any:
    """A valid answer to a question of the page (numbers at their minimum, the first option)."""
    if question["kind"] == "number":
        return question["min"] if question["min"] is not None else 1
    if question["kind"] == "choice":
        return question["options"][0]
    return "It could slow down near the object it wants."


class Walker:
    """One participant: a loop over the state the server reports."""

    def __init__(
        self,
        http: aiohttp.ClientSession,
        *,
        url_params: dict[str, str] | None = None,
        rank: RankPolicy = random_ranking,
        seed: int | None = None,
        poll_s: float = PAGE_POLL_S,
        think_s: float = 0.0,
        deadline_s: float = 600.0,
        attach_viewer: bool = False,
    ) -> None:
        self.http = http
        self.rank = rank
        self.rng = random.Random(seed)
        self.poll_s = poll_s
        self.think_s = think_s
        self.deadline = time.monotonic() + deadline_s
        self.attach_viewer = attach_viewer
        self.viewer: asyncio.Task[None] | None = None
        self.run = ParticipantRun(url_params=dict(url_params or {}))
        self.resume_key = secrets.token_urlsafe(24)

    async def request(
        self,
        kind: str,
        method: str,
        path: str,
        body: dict[str, Any] | None = None,
        *,
        headers: Mapping[str, str] | None = None,
    ) -> Reply:
        """Send until the server answers with anything but a retryable failure (waiting as the
        server's Retry-After asks, when it does)."""
        wait = RETRY_FIRST_S
        while True:
            started = time.perf_counter()
            asked = 0.0
            try:
                async with self.http.request(method, path, json=body, headers=headers) as response:
                    text = await response.text()
                    status = response.status
                    asked = _seconds(response.headers.get("Retry-After"))
            except (TimeoutError, aiohttp.ClientError) as exc:
                self.record(RequestRecord(kind, 0, time.perf_counter() - started))
                reason = f"{type(exc).__name__}"
            else:
                elapsed = time.perf_counter() - started
                self.record(RequestRecord(kind, status, elapsed))
                if status not in RETRY_STATUSES:
                    return Reply(method, path, status, _json_or_none(text), text)
                reason = f"HTTP {status}"
            pause = max(wait * (0.5 + self.rng.random()), asked)
            if time.monotonic() + pause > self.deadline:
                raise GaveUp(f"{method} {path}: {reason}, still failing at the deadline")
            await asyncio.sleep(pause)
            wait = min(wait * RETRY_FACTOR, RETRY_MAX_S)

    def record(self, attempt: RequestRecord) -> None:
        """Keep one HTTP attempt in the run (a subclass may also watch them as they happen)."""
        self.run.requests.append(attempt)

    async def state(self) -> dict[str, Any]:
        response = await self.request("state", "GET", self._api())
        expect_status(response, 200)
        return response.json()

    def _api(self, suffix: str = "") -> str:
        assert self.run.token is not None
        return f"/api/participants/{self.run.token}{suffix}"

    async def enrol(self) -> None:
        # A retried enrolment is safe only for links with an external id: it resumes, since the
        # retry carries the same resume key (the crowd's walkers share one cookie jar, so the
        # browser's cookie would not tell them apart).
        body = {"url_params": self.run.url_params, "resume_key": self.resume_key}
        response = await self.request("enrol", "POST", "/api/participants", body)
        expect_status(response, 200, 201)
        self.run.token = response.json()["token"]

    async def walk(self) -> ParticipantRun:
        """Enrol, then do every step until the completion page."""
        try:
            await self.enrol()
            state = await self.state()
            while state["step"]["kind"] not in (StepKind.DONE, StepKind.DECLINED):
                if time.monotonic() > self.deadline:
                    raise GaveUp(f"still at step {state['step']} at the deadline")
                state = await self.do_step(state)
            self.run.finished = state["step"]["kind"]
        except (GaveUp, AssertionError) as exc:
            self.run.error = str(exc)
        finally:
            await self.detach_viewer()
        return self.run

    async def do_step(self, state: dict[str, Any]) -> dict[str, Any]:
        step = state["step"]
        kind = step["kind"]
        if kind == StepKind.PLAY:
            return await self.play(state)
        if kind == StepKind.RANK:
            await self.think(state)
            ranking = await self.ranking_for(state)
            body = {"trial": step["trial"], "section": step["section"], "ranking": ranking}
            stored = await self.submit("ranking", self._api("/rankings"), body)
            if stored is not None:
                self.run.rankings[(step["trial"], step["section"])] = stored["ranking"]
            return await self.state()
        value: dict[str, Any]
        if kind == StepKind.CONSENT:
            value = {"agree": True}
        elif kind == StepKind.CHECK:
            value = dict(SCREEN)
        elif kind in (StepKind.QUESTION, StepKind.DEMOGRAPHICS):
            value = {q["id"]: answer_for(q) for q in state["page"]["questions"]}
        else:  # instructions
            value = {}
        await self.think(state)
        stored = await self.submit(
            "answer", self._api("/answers"), {"step": step["index"], "value": value}
        )
        if stored is not None:
            self.run.answers[stored["step"]] = stored["value"]
        return await self.state()

    async def ranking_for(self, state: dict[str, Any]) -> list[int]:
        """The ranking to submit at this rank step (the rank policy's)."""
        return self.rank(state, self.rng)

    async def submit(self, kind: str, path: str, body: dict[str, Any]) -> dict[str, Any] | None:
        """POST with a fresh idempotency key (kept across retries); the stored row, or None.

        None means the step had moved on (409): a lost response whose retry came too late is
        resolved by reading the state again, as the page does.
        """
        body = {**body, "idempotency_key": secrets.token_hex(12)}
        response = await self.request(kind, "POST", path, body)
        if response.status == 409:
            return None
        expect_status(response, 200, 201)
        return response.json()

    async def play(self, state: dict[str, Any]) -> dict[str, Any]:
        step = state["step"]
        body = {"trial": step["trial"], "section": step["section"]}
        pressed = time.monotonic()
        while state["step"] == step:
            # Not queued (or cleared by a restart): press Play.
            if state["playback"] == PlaybackState.IDLE:
                response = await self.request("play", "POST", self._api("/play"), body)
                if response.status != 409:
                    expect_status(response, 202)
                    self.run.plays += 1
                pressed = time.monotonic()
            elif (
                self.attach_viewer
                and self.viewer is None
                and state["playback"] == PlaybackState.WAITING_FOR_VIEWER
                and state["viewers"] == 0
                and time.monotonic() - pressed > VIEWER_GRACE_S
            ):  # held for a view (a section that starts anyway is "waiting" only briefly)
                self.viewer = asyncio.create_task(self._watch())
            await asyncio.sleep(self.poll_s)
            state = await self.state()
            if time.monotonic() > self.deadline:
                raise GaveUp(f"section {step} never finished playing")
        return state

    async def _watch(self) -> None:
        """Be the participant's 3D view: connect as viser's client does and read every frame."""
        from app.simulate.viewer_attach import SUBPROTOCOL, camera_message  # imports viser

        wait = RETRY_FIRST_S
        while True:
            try:
                async with self.http.ws_connect(
                    f"/viewer/{self.run.token}", protocols=(SUBPROTOCOL,), max_msg_size=0
                ) as ws:
                    await ws.send_bytes(camera_message())  # the first one attaches the view
                    async for _message in ws:
                        pass
            except (TimeoutError, aiohttp.ClientError):
                pass
            await asyncio.sleep(wait * (0.5 + self.rng.random()))  # reconnect, as the page does
            wait = min(wait * RETRY_FACTOR, RETRY_MAX_S)

    async def detach_viewer(self) -> None:
        """Close the 3D view, if one was opened."""
        if self.viewer is not None:
            self.viewer.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self.viewer
            self.viewer = None

    async def think(self, state: dict[str, Any]) -> None:
        """Take about `think_s` (0.5 to 1.5 times it: people differ) before answering, polling
        like the page does while ranking."""
        end = time.monotonic() + self.think_s * self.rng.uniform(0.5, 1.5)
        while time.monotonic() < end:
            await asyncio.sleep(min(self.poll_s, max(0.0, end - time.monotonic())))
            if state["step"]["kind"] == StepKind.RANK:
                await self.state()


def _seconds(retry_after: str | None) -> float:
    """Retry-After in seconds (0 when absent or a date, which the server never sends)."""
    try:
        return max(0.0, float(retry_after)) if retry_after else 0.0
    except ValueError:
        return 0.0


def _json_or_none(text: str) -> Any:
    try:
        return json.loads(text)
    except ValueError:
        return None


def expect_status(response: Reply, *statuses: int) -> None:
    """AssertionError naming the request unless the response has one of these statuses."""
    if response.status not in statuses:
        raise AssertionError(
            f"{response.method} {response.path}: expected "
            f"{'/'.join(map(str, statuses))}, got {response.status}: {response.text[:300]}"
        )
