"""Scaling out: two `python -m app serve` processes on one database, behind Debian's nginx with
the repository's proxy configuration (deploy/nginx-scale.conf).

A crowd walks the study through the proxy, some with a scripted 3D view on the proxy too:
everybody finishes, no 5xx, every request of a participant reaches one process (the
X-Study-Process header), each 3D view reaches the process that plays its sections, both
processes serve participants, every acknowledged answer is stored once. And a restart of one
process clears only its own interrupted sections, while a section of a process that stopped is
taken over by the other.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import re
import threading
import time
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

import aiohttp
import httpx
import pytest
import websockets
from alembic import command
from sqlalchemy import create_engine, text

from app.core.migrate import alembic_config, upgrade_to_head
from app.simulate.server import ServerProcess
from app.simulate.walker import ParticipantRun, Walker
from tests.support import viewer_client
from tests.support.checkpoints import Checkpoints, held
from tests.support.databases import ON_POSTGRESQL, POSTGRES_URL
from tests.support.load import ARTIFACTS, server_env
from tests.support.proxy import ProxyUnavailable, ScaledOut, nginx_binary
from tests.support.stored import check_acknowledged, read_stored

SCALE_PARTICIPANTS = int(os.environ.get("STUDY_TEST_SCALE_PARTICIPANTS", "40"))
WITH_VIEWER = 10  # the first ones open their 3D view through the proxy
DEADLINE_S = 180.0
VIEWER_ATTACH_S = 30.0
RESTART_PARTICIPANTS = 16
RESTART_CHECKPOINT = 4  # the crowd waits before its 4th ranking of 18 for app-2 to go down
PROCESS_HEADER = "X-Study-Process"


def _needs_postgres_and_nginx() -> str:
    if not POSTGRES_URL:
        pytest.skip("STUDY_TEST_POSTGRES_URL is not set")
    if nginx_binary() is None:
        pytest.skip("nginx is not installed (make test and .ci/run install it as root)")
    return POSTGRES_URL


class ViewingWalker(Walker):
    """A participant whose 3D view (a scripted viser client) connects through the proxy once
    enrolled; the walk goes on once their state, read through the proxy, counts the view."""

    def __init__(self, http: aiohttp.ClientSession, *, ws_base: str, **options: Any) -> None:
        super().__init__(http, **options)
        self.ws_base = ws_base
        self.ws: websockets.ClientConnection | None = None
        self.drain: asyncio.Task[int] | None = None
        self.attached_after_s: float | None = None

    async def enrol(self) -> None:
        await super().enrol()
        started = time.monotonic()
        self.ws = await viewer_client.connect(f"{self.ws_base}/viewer/{self.run.token}")
        self.drain = asyncio.create_task(_read_all(self.ws))
        while (await self.state())["viewers"] < 1:
            if time.monotonic() - started > VIEWER_ATTACH_S:
                raise AssertionError("the 3D view never attached where the state is read")
            await asyncio.sleep(0.1)
        self.attached_after_s = time.monotonic() - started

    async def close(self) -> int:
        if self.ws is not None:
            await self.ws.close()
        return await self.drain if self.drain is not None else 0


async def _read_all(ws: websockets.ClientConnection) -> int:
    """Read (and count) every frame, as a browser does, until the socket closes."""
    frames = 0
    with contextlib.suppress(websockets.ConnectionClosed):
        async for _frame in ws:
            frames += 1
    return frames


async def _walk_through(
    base_url: str,
    n: int,
    with_viewer: int,
    *,
    checkpoints: Checkpoints | None = None,
    responses: list[tuple[str, str, int, str | None]] | None = None,
) -> tuple[list[ParticipantRun], list[tuple[str, str, int, str | None]], list[ViewingWalker]]:
    """The crowd through the proxy (held at `checkpoints` if given); every response's method,
    path, status and process, appended to `responses` as they come."""
    responses = [] if responses is None else responses

    async def on_end(_session: Any, _context: Any, params: aiohttp.TraceRequestEndParams) -> None:
        headers = params.response.headers
        responses.append(
            (params.method, params.url.path, params.response.status, headers.get(PROCESS_HEADER))
        )

    trace = aiohttp.TraceConfig()
    trace.on_request_end.append(on_end)
    connector = aiohttp.TCPConnector(limit=n + 10)
    timeout = aiohttp.ClientTimeout(total=30)
    viewers: list[ViewingWalker] = []
    async with aiohttp.ClientSession(
        base_url, connector=connector, timeout=timeout, trace_configs=[trace]
    ) as http:

        def walker(i: int) -> Walker:
            options: dict[str, Any] = {
                "url_params": {"participant_label": f"scale-{i}"},
                "seed": i,
                "deadline_s": DEADLINE_S,
            }
            if i >= with_viewer:
                plain = held(Walker, checkpoints) if checkpoints else Walker
                return plain(http, **options)
            viewing_class = held(ViewingWalker, checkpoints) if checkpoints else ViewingWalker
            viewing = viewing_class(http, ws_base=base_url.replace("http", "ws", 1), **options)
            viewers.append(viewing)
            return viewing

        walkers = [walker(i) for i in range(n)]
        runs = list(await asyncio.gather(*(w.walk() for w in walkers)))
        for viewing in viewers:
            await viewing.close()
    return runs, responses, viewers


def _wait_for(condition: Any, timeout_s: float = DEADLINE_S) -> None:
    """Wait for a state of the crowd (a hang fails after `timeout_s`, a slow machine never)."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "the crowd never reached the state waited for"
        time.sleep(0.05)


def _events(database_url: str, kind: str) -> list[tuple[str, Any]]:
    engine = create_engine(database_url)
    try:
        with engine.connect() as connection:
            return [
                (token, json.loads(detail) if isinstance(detail, str) else detail)
                for token, detail in connection.execute(
                    text(
                        "SELECT p.token, e.detail FROM events e JOIN participants p "
                        "ON p.id = e.participant_id WHERE e.kind = :kind ORDER BY e.id"
                    ),
                    {"kind": kind},
                )
            ]
    finally:
        engine.dispose()


@ON_POSTGRESQL
def test_a_crowd_through_the_proxy_stays_with_one_process_each(plan_cache: Path) -> None:
    url = _needs_postgres_and_nginx()
    command.downgrade(alembic_config(url), "base")  # both processes migrate it as they start
    env = server_env(
        url,
        plan_cache,
        STUDY_VIEWER_ENABLED="true",
        STUDY_REQUIRE_VIEWER="false",  # only some participants open a view
        STUDY_SECRET_KEY="scale-test-secret",
    )
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    started = time.monotonic()
    try:
        scaled = ScaledOut(env, 2, log_dir=ARTIFACTS, log_prefix="test_scale")
    except ProxyUnavailable as exc:
        pytest.skip(str(exc))
    with scaled:
        up = time.monotonic() - started
        runs, responses, viewers = asyncio.run(
            _walk_through(scaled.base_url, SCALE_PARTICIPANTS, WITH_VIEWER)
        )
        walked = time.monotonic() - up - started
        # Every process serves the same viewer page and shared assets (robot mesh data, viser's
        # client): the proxy sends asset requests by address, not to one process for all.
        token = runs[0].token
        pages = [httpx.get(f"{s.base_url}/viewer/{token}", timeout=30) for s in scaled.servers]
        assert [page.status_code for page in pages] == [200, 200]
        urls = [set(re.findall(r'"(/viewer/assets/[^"]+)"', page.text)) for page in pages]
        assert urls[0] == urls[1] and len(urls[0]) == 4, urls  # mesh data, script, styles, decoder
        for asset_url in sorted(urls[0]):
            tags = {httpx.get(f"{s.base_url}{asset_url}").headers["etag"] for s in scaled.servers}
            assert len(tags) == 1, (asset_url, tags)
            via_proxy = httpx.get(f"{scaled.base_url}{asset_url}")
            assert via_proxy.status_code == 200
            # Keyed like /healthz, by the client's address (the token key would be "assets").
            by_address = httpx.get(f"{scaled.base_url}/healthz").headers["x-study-process"]
            assert via_proxy.headers["x-study-process"] == by_address
        proxy_errors = scaled.proxy.error_log()

    assert [run.error for run in runs if run.error] == []
    assert sum(run.finished == "done" for run in runs) == SCALE_PARTICIPANTS
    assert [r for r in responses if r[2] >= 500] == []
    assert all(r.status < 500 for run in runs for r in run.requests)
    assert sum(1 for run in runs for r in run.requests if r.status == 0) == 0
    assert "[error]" not in proxy_errors and "[crit]" not in proxy_errors, proxy_errors

    processes: dict[str, set[str | None]] = defaultdict(set)
    for _method, path, _status, process in responses:
        parts = path.split("/")
        if path.startswith("/api/participants/") and len(parts) > 3:
            processes[parts[3]].add(process)
    tokens = {run.token for run in runs}
    assert set(processes) == tokens and len(tokens) == SCALE_PARTICIPANTS
    split = {token: next(iter(seen)) for token, seen in processes.items() if len(seen) == 1}
    assert len(split) == len(tokens), {t: s for t, s in processes.items() if len(s) != 1}
    served = Counter(split.values())
    assert set(served) == set(scaled.names), served  # both served participants

    # Each view reached the process that plays its participant's sections, and saw them.
    assert all(v.attached_after_s is not None for v in viewers)
    assert _events(url, "playback_interrupted") == []  # nobody was moved or cut off
    attached = {token for token, _ in _events(url, "viewer_attached")}
    assert attached == {v.run.token for v in viewers}

    stored = read_stored(url)
    # The load study: 9 motions (8 and the practice) ranked twice each, and 5 answer pages.
    assert check_acknowledged(runs, stored) == SCALE_PARTICIPANTS * (9 * 2 + 5)
    print(
        f"\n2 processes behind nginx: {SCALE_PARTICIPANTS} participants ({WITH_VIEWER} with a "
        f"3D view) in {walked:.1f} s after a {up:.1f} s start, {len(responses)} requests, "
        f"served {dict(sorted(served.items()))}"
    )


@ON_POSTGRESQL
def test_a_process_restarting_behind_the_proxy_keeps_its_participants(plan_cache: Path) -> None:
    """The proxy never moves anybody: while one process restarts its participants' requests
    fail (the page retries them), then they go on there; only its own sections are cleared."""
    url = _needs_postgres_and_nginx()
    command.downgrade(alembic_config(url), "base")
    env = server_env(url, plan_cache, STUDY_SECRET_KEY="scale-test-secret")
    try:
        scaled = ScaledOut(env, 2, log_dir=ARTIFACTS, log_prefix="test_scale_restart")
    except ProxyUnavailable as exc:
        pytest.skip(str(exc))
    result: dict[str, Any] = {}
    checkpoints = Checkpoints([RESTART_CHECKPOINT], RESTART_PARTICIPANTS)
    live: list[tuple[str, str, int, str | None]] = []
    with scaled:

        def walk() -> None:
            result["walk"] = asyncio.run(
                _walk_through(
                    scaled.base_url,
                    RESTART_PARTICIPANTS,
                    0,
                    checkpoints=checkpoints,
                    responses=live,
                )
            )

        walkers = threading.Thread(target=walk)
        walkers.start()
        try:
            checkpoints.wait_until_held(0)  # everybody mid-study
            scaled.servers[1].kill()  # SIGKILL app-2...
            checkpoints.release(0)
            _wait_for(lambda: any(status == 502 for _m, _p, status, _s in list(live)))
            scaled.servers[1].start()  # ...and start it again once its participants saw it gone
        finally:
            checkpoints.release_all()
            walkers.join(timeout=DEADLINE_S)
        assert not walkers.is_alive(), "somebody got stuck"
    runs, responses, _viewers = result["walk"]
    assert [run.error for run in runs if run.error] == []
    assert sum(run.finished == "done" for run in runs) == RESTART_PARTICIPANTS
    assert {status for _m, _p, status, _process in responses if status >= 500} == {502}
    processes: dict[str, set[str]] = defaultdict(set)
    for _method, path, _status, process in responses:
        parts = path.split("/")
        if path.startswith("/api/participants/") and len(parts) > 3 and process:
            processes[parts[3]].add(process)
    assert all(len(seen) == 1 for seen in processes.values()), processes  # nobody moved
    on = {token: next(iter(seen)) for token, seen in processes.items()}
    interrupted = {token for token, _detail in _events(url, "playback_interrupted")}
    assert {on[token] for token in interrupted} <= {"app-2"}  # app-1's sections untouched
    stored = read_stored(url)
    assert check_acknowledged(runs, stored) == RESTART_PARTICIPANTS * (9 * 2 + 5)
    print(
        f"\nrestart behind nginx: {RESTART_PARTICIPANTS} participants, "
        f"{sum(1 for r in responses if r[2] == 502)} requests refused while app-2 restarted, "
        f"{len(interrupted)} section(s) of app-2 cleared, served {dict(Counter(on.values()))}"
    )


# -- restarts ----------------------------------------------------------------------------------

SCREEN = {"webgl": True, "width": 1400, "height": 900}


def _at_first_play(http: httpx.Client) -> str:
    """A new participant at their first section, on the process `http` talks to."""
    token = http.post("/api/participants", json={"url_params": {}}).json()["token"]
    for value in ({"agree": True}, SCREEN, {}):
        step = http.get(f"/api/participants/{token}").json()["step"]["index"]
        answer = http.post(
            f"/api/participants/{token}/answers", json={"step": step, "value": value}
        )
        assert answer.status_code == 201, answer.text
    return token


def _play(http: httpx.Client, token: str) -> dict[str, Any]:
    response = http.post(f"/api/participants/{token}/play", json={"trial": 0, "section": 1})
    assert response.status_code == 202, response.text
    return response.json()


def _playback(http: httpx.Client, token: str) -> str:
    return str(http.get(f"/api/participants/{token}").json()["playback"])


@ON_POSTGRESQL
def test_a_restart_clears_only_its_own_sections_and_a_stopped_process_is_taken_over(
    plan_cache: Path,
) -> None:
    """Each section waits for a 3D view that never comes, so it stays unfinished: a restart
    of one process clears its own, not the other's; the sections of a process that stopped
    for good are taken over by the other one, and play there. (PostgreSQL: a second process
    on one SQLite file refuses to start, tests/app/served/test_served_process.py.)"""
    if not POSTGRES_URL:
        pytest.skip("STUDY_TEST_POSTGRES_URL is not set")
    backend_url = POSTGRES_URL
    command.downgrade(alembic_config(backend_url), "base")
    upgrade_to_head(backend_url)
    env = server_env(
        backend_url, plan_cache, STUDY_VIEWER_ENABLED="true", STUDY_REQUIRE_VIEWER="true"
    )
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    a, b = (
        ServerProcess(
            {**env, "STUDY_PROCESS_NAME": name},
            log_path=ARTIFACTS / f"test_restart-{backend_url.split(':')[0]}-{name}.log",
        )
        for name in ("app-1", "app-2")
    )
    try:
        for server in (a, b):
            server.log_path.unlink(missing_ok=True)  # type: ignore[union-attr]
            server.start()
        with httpx.Client(base_url=a.base_url) as on_a, httpx.Client(base_url=b.base_url) as on_b:
            p, q = _at_first_play(on_a), _at_first_play(on_b)
            assert _play(on_a, p)["playback"] == "waiting_for_viewer"
            assert _play(on_b, q)["playback"] == "waiting_for_viewer"
            assert on_a.get("/healthz").headers[PROCESS_HEADER] == "app-1"

            b.restart()  # SIGKILL, start: app-2 clears its own section, not app-1's
            assert _playback(on_b, q) == "idle"
            assert _playback(on_a, p) == "waiting_for_viewer"
            assert [t for t, _ in _events(backend_url, "playback_interrupted")] == [q]

            assert _play(on_b, q)["playback"] == "waiting_for_viewer"
            b.kill()  # app-2 is gone for good: q's requests now reach app-1
            assert _playback(on_a, q) == "idle"  # a section app-1 does not play
            assert _play(on_a, q)["playback"] == "waiting_for_viewer"  # taken over
            moved = [d for t, d in _events(backend_url, "playback_interrupted") if t == q]
            assert moved[-1] == {"trial": 0, "section": 1, "reason": "moved to another process"}

            async def watch() -> None:  # q's view on app-1: the section plays there
                viewer = await viewer_client.connect(f"ws://127.0.0.1:{a.port}/viewer/{q}")
                try:
                    deadline = time.monotonic() + 30
                    while on_a.get(f"/api/participants/{q}").json()["step"]["kind"] == "play":
                        assert time.monotonic() < deadline, "the taken-over section never ended"
                        await asyncio.sleep(0.1)
                finally:
                    await viewer.close()

            asyncio.run(watch())
            assert on_a.get(f"/api/participants/{q}").json()["step"]["kind"] == "rank"
            assert _playback(on_a, p) == "waiting_for_viewer"  # still waiting for its view
    finally:
        a.stop()
        b.stop()
