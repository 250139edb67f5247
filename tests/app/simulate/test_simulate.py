"""`python -m app simulate`: simulated participants through the HTTP API, and its summary."""

from __future__ import annotations

import asyncio
import http.server
import io
import os
import random
import re
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import aiohttp
import numpy as np
import pytest
from aiohttp import web
from sqlalchemy import create_engine, select
from sqlalchemy.orm import Session

from app.__main__ import main
from app.core.config import Settings
from app.models import Event, Participant, Ranking, Trial
from app.simulate import observers
from app.simulate.command import (
    PLAIN_PROGRESS_EVERY_S,
    Tally,
    basic_auth,
    plan,
    timing_note,
)
from app.simulate.crowd import run_crowd
from app.simulate.observers import ModelParticipant, Observer, Seen, shown_motion
from app.simulate.server import free_port
from app.simulate.walker import ParticipantRun, Walker
from app.study.definition_loader import load_definition
from app.study.runtime import build_runtime
from app.vocabulary import duration_words
from planners import ObserverParams, observer_evidence, point_position_ranking
from tests.support.live import LiveServer
from tests.support.paths import LOAD_STUDY, REPO_ROOT, SMALL_STUDY
from tests.support.settings import ADMIN_PASSWORD

TABLE_ROW = re.compile(r"^(\S+)\s+(\S+)\s+(\d+)\s+(\d+)\s+(\d\.\d{3})$", re.MULTILINE)


@contextmanager
def _session(database_url: str) -> Iterator[Session]:
    """The database itself, read directly (not through the server)."""
    engine = create_engine(database_url)
    try:
        with Session(engine) as session:
            yield session
    finally:
        engine.dispose()


def _stored(database_url: str) -> tuple[list[Participant], Counter, Counter]:
    """Participants, and per (block, planner, section) of non-practice trials the rankings and
    the rankings with the target first."""
    with _session(database_url) as session:
        people = list(session.scalars(select(Participant)))
        rows = session.execute(
            select(Trial.block, Trial.planner, Ranking.section, Ranking.ranking, Trial.target_id)
            .join(Ranking, Ranking.trial_id == Trial.id)
            .where(Trial.is_practice.is_(False))
        ).all()
    rankings = Counter((b, p, s) for b, p, s, _r, _t in rows)
    correct = Counter((b, p, s) for b, p, s, r, t in rows if r[0] == t)
    return people, rankings, correct


def _printed(stdout: str) -> dict[tuple[str, str, int], tuple[int, float]]:
    return {(b, p, int(s)): (int(n), float(top1)) for b, p, s, n, top1 in TABLE_ROW.findall(stdout)}


def _agrees(stdout: str, rankings: Counter, correct: Counter) -> None:
    printed = _printed(stdout)
    assert printed.keys() == rankings.keys()
    for key, (n, top1) in printed.items():
        assert n == rankings[key]
        assert top1 == pytest.approx(correct[key] / n, abs=5e-4 + 1e-9)  # printed to 3 places


@pytest.mark.slow
def test_the_command_serves_the_study_walks_participants_and_summarises(tmp_path: Path) -> None:
    kept = tmp_path / "simulated.db"
    env = {
        **os.environ,
        "STUDY_DEFINITION": str(SMALL_STUDY),
        "STUDY_CACHE_DIR": str(tmp_path / "cache"),
        "STUDY_DATABASE_URL": f"sqlite:///{tmp_path / 'not-this-one.db'}",
    }
    args = ["-n", "4", "--seed", "7", "--concurrency", "2", "--playback-speed", "100"]
    done = subprocess.run(
        [sys.executable, "-m", "app", "simulate", *args, "--keep-database", str(kept)],
        env=env,
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "4 completed, 0 failed" in done.stdout and "0 5xx" in done.stdout
    assert "(observer random, seed 7, 2 at a time)" in done.stdout
    assert f"The database is kept at {kept}." in done.stdout
    assert "simulating [" in done.stderr and "4/4 done, 0 failed" in done.stderr
    assert not (tmp_path / "not-this-one.db").exists()  # the own server has its own database
    people, rankings, correct = _stored(f"sqlite:///{kept}")
    assert [(p.kind, p.status) for p in people] == [("simulated", "completed")] * 4
    assert all(set(p.url_params) == {"simulated"} for p in people)  # the signed link
    assert sum(rankings.values()) == 4 * 2  # one trial ranked after sections 1 and 2
    _agrees(done.stdout, rankings, correct)
    assert "Top-1 accuracy of the 8 stored rankings of the 4 who completed" in done.stdout


def test_without_keep_the_temporary_database_goes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("STUDY_DEFINITION", str(SMALL_STUDY))
    monkeypatch.setenv("STUDY_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # where the temporary folder is made
    monkeypatch.setattr("tempfile.tempdir", None)
    assert main(["simulate", "-n", "1", "--playback-speed", "100"]) == 0
    out = capsys.readouterr().out
    assert "1 completed, 0 failed" in out and "database was removed" in out
    assert not list(tmp_path.glob("study-simulate-*"))


@pytest.fixture
def served(live_server: LiveServer) -> str:
    return live_server()


def test_against_a_running_server_with_its_admin_password(
    served: str,
    settings: Settings,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.setenv("STUDY_ADMIN_PASSWORD", ADMIN_PASSWORD)
    assert main(["simulate", "-n", "3", "--base-url", served + "/", "--seed", "1"]) == 0
    captured = capsys.readouterr()
    assert f"Simulated 3 participants at {served} " in captured.out
    assert "Delete simulated removes them all" in captured.out
    # Before anyone starts: the server's speed and what the crowd will take at least
    playback = _playback(served)
    assert playback["playback_speed"] == settings.playback_speed
    each = duration_words(playback["seconds_per_participant"])
    assert (
        f"The server plays sections at {settings.playback_speed:g} x real time "
        f"(STUDY_PLAYBACK_SPEED): each participant watches {each} of motion"
    ) in captured.err
    assert (
        f"3 participants, 3 at a time: at least {each} (the motion alone; requests add to it)."
        in captured.err
    )
    people, rankings, correct = _stored(settings.database_url)
    assert [p.kind for p in people] == ["simulated"] * 3
    _agrees(captured.out, rankings, correct)


def _playback(served: str) -> dict[str, float]:
    async def read() -> dict[str, float]:
        async with aiohttp.ClientSession(served) as http:
            auth = basic_auth("admin", ADMIN_PASSWORD)
            async with http.get("/api/admin/study/playback", headers=auth) as response:
                assert response.status == 200
                return dict(await response.json())

    return asyncio.run(read())


class _Log(io.StringIO):
    """A stream that is not a terminal (a log file, a pipe)."""

    def isatty(self) -> bool:
        return False


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _walker_progress(tally: Tally, walker: object, done: int) -> None:
    tally.step(walker, {"done": done, "total": 10})  # type: ignore[arg-type]


def test_progress_on_a_log_is_a_line_every_few_seconds_not_one_per_poll() -> None:
    now = [100.0]
    log = _Log()
    tally = Tally(2, log, clock=lambda: now[0])
    walkers = (object(), object())
    for tick in range(1, 25):  # a poll every 0.5 s for 12 s
        now[0] = 100.0 + 0.5 * tick
        _walker_progress(tally, walkers[tick % 2], tick // 2)
    lines = log.getvalue().splitlines()
    every = PLAIN_PROGRESS_EVERY_S
    assert len(lines) == int(12 / every)  # at 5 s and 10 s
    assert "\r" not in log.getvalue()  # lines, no bar redrawn in place
    assert lines[0].endswith(f"{every:6.1f} s") and lines[1].endswith(f"{2 * every:6.1f} s")
    assert "0/2 done, 0 failed" in lines[-1]
    tally.finished(ParticipantRun(finished="done"))
    assert len(log.getvalue().splitlines()) == len(lines)  # no line per participant either
    tally.close()
    assert log.getvalue().splitlines()[-1].startswith("simulating [")
    assert "1/2 done, 0 failed" in log.getvalue().splitlines()[-1]


def test_progress_on_a_terminal_is_a_bar_redrawn_in_place() -> None:
    now = [0.0]
    terminal = _Terminal()
    tally = Tally(1, terminal, clock=lambda: now[0])
    walker = object()
    _walker_progress(tally, walker, 1)  # too soon after the start: not drawn
    assert terminal.getvalue() == ""
    now[0] = 1.0
    _walker_progress(tally, walker, 5)
    assert terminal.getvalue().startswith("\rsimulating [") and " 50%" in terminal.getvalue()
    tally.finished(ParticipantRun(finished="done"))  # a finish is drawn at once
    assert terminal.getvalue().count("\r") == 2 and "\n" not in terminal.getvalue()
    tally.close()
    assert terminal.getvalue().endswith("1/1 done, 0 failed     1.0 s\n")


def test_the_timing_note_counts_waves_of_concurrency() -> None:
    playback = {"playback_speed": 2.0, "motion_seconds": 200.0, "seconds_per_participant": 100.0}
    note = timing_note(plan(participants=30, concurrency=20, base_url="http://h"), playback)
    assert note == (
        "The server plays sections at 2 x real time (STUDY_PLAYBACK_SPEED): each participant "
        "watches 1 min 40 s of motion (3 min 20 s at real time); 30 participants, 20 at a "
        "time: at least 3 min 20 s (the motion alone; requests add to it).\n"
    )
    own = timing_note(plan(participants=4, concurrency=2), playback)
    assert "(--playback-speed)" in own and "at least 3 min 20 s (the motion alone" in own
    assert timing_note(plan(participants=1), {}).startswith("The server does not say")


def test_a_wrong_admin_password_enrols_nobody(
    served: str,
    settings: Settings,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.chdir(settings.cache_dir.parent)  # no data/admin-password here
    for password in ("not-it", None):
        if password is None:
            monkeypatch.delenv("STUDY_ADMIN_PASSWORD", raising=False)
            expected = "set STUDY_ADMIN_PASSWORD to the server's dashboard password"
        else:
            monkeypatch.setenv("STUDY_ADMIN_PASSWORD", password)
            expected = "refused the admin password"
        assert main(["simulate", "-n", "2", "--base-url", served]) == 2
        assert expected in capsys.readouterr().err
    assert _stored(settings.database_url)[0] == []


def test_a_section_held_for_the_3d_view_gets_a_scripted_viewer(
    settings: Settings,
    live_server: LiveServer,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.setenv("STUDY_ADMIN_PASSWORD", ADMIN_PASSWORD)
    assert main(["simulate", "-n", "1", "--base-url", live_server(viewer_speed=50.0)]) == 0
    assert "1 completed, 0 failed" in capsys.readouterr().out
    with _session(settings.database_url) as session:
        kinds = set(session.scalars(select(Event.kind)))
    assert {"viewer_attached", "playback_started", "playback_ended"} <= kinds


def _nearest_at_the_cut(seen: Seen, rng: random.Random) -> list[int]:
    """A test observer that watches: objects by x-y distance from the gripper at the cut."""
    motion = seen.watched()
    assert motion.path.shape[1] == 3 and len(motion.path) == len(motion.times)
    assert motion.times[0] == 0 and len(motion.object_ids) == len(motion.object_positions)
    order = point_position_ranking(motion.path[-1], motion.object_positions)
    return [motion.object_ids[i] for i in order[: seen.ranking_size]]


@pytest.fixture
def watching(served: str, settings: Settings, monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The command with a test observer that watches, against the served small study."""
    test_observer = Observer(
        "nearest-at-cut", "test: nearest at the cut", True, lambda _rng: _nearest_at_the_cut
    )
    monkeypatch.setitem(observers.OBSERVERS, test_observer.name, test_observer)
    monkeypatch.setenv("STUDY_ADMIN_PASSWORD", ADMIN_PASSWORD)
    monkeypatch.setenv("STUDY_CACHE_DIR", str(settings.cache_dir))
    return ["simulate", "-n", "2", "--base-url", served, "--observer", test_observer.name]


def test_an_observer_that_watches_gets_the_motion_up_to_the_cut(
    watching: list[str],
    settings: Settings,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.setenv("STUDY_DEFINITION", str(SMALL_STUDY))
    assert main(watching) == 0
    out = capsys.readouterr().out
    _people, rankings, correct = _stored(settings.database_url)
    _agrees(out, rankings, correct)
    # Every stored ranking is the one of the trial's own motion at the end of its section.
    runtime = build_runtime(
        load_definition(SMALL_STUDY), rate_hz=settings.playback_hz, cache_dir=settings.cache_dir
    )
    with _session(settings.database_url) as session:
        stored = session.execute(
            select(
                Trial.block, Trial.target_id, Trial.planner, Ranking.section, Ranking.ranking
            ).join(Ranking, Ranking.trial_id == Trial.id)
        ).all()
    assert len(stored) == 2 * 2 * 2  # two participants, practice and trial, sections 1 and 2
    for block, target, planner, section, ranking in stored:
        trajectory = runtime.motion(block, target, planner).trajectory
        at_cut = trajectory.p_base_gripper[trajectory.section_slice(section)[1]]
        layout = runtime.layouts[block]
        order = point_position_ranking(at_cut, layout.positions)
        assert ranking == [layout.ids[i] for i in order[:5]], (target, section)


def test_an_observer_that_watches_refuses_a_server_with_another_study(
    watching: list[str],
    settings: Settings,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.setenv("STUDY_DEFINITION", str(LOAD_STUDY))
    assert main(watching) == 2
    err = capsys.readouterr().err
    assert "runs another study" in err and "point STUDY_DEFINITION at the server's" in err
    assert _stored(settings.database_url)[0] == []


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-n", "0"], "--participants must be from 1 to 100000, got 0"),
        (["-n", "-3"], "--participants must be from 1 to 100000, got -3"),
        (["-n", "2", "--concurrency", "0"], "--concurrency must be from 1"),
        (["-n", "2", "--observer", "psychic"], "unknown observer 'psychic'; the observers are:"),
        (["-n", "2", "--base-url", "ftp://example.org"], "--base-url must be an http(s) URL"),
        (["-n", "2", "--base-url", "localhost:8000"], "--base-url must be an http(s) URL"),
        (["-n", "2", "--base-url", "http://:8000"], "--base-url must be an http(s) URL"),
        (["-n", "2", "--base-url", "http://h:99999"], "--base-url has an invalid port"),
        (["-n", "2", "--base-url", "http://h/study"], "the server's root"),
        (["-n", "2", "--base-url", "http://admin:pw@h"], "carries no user or password"),
        (["-n", "2", "--base-url", "http://h", "--keep-database", "x.db"], "own server"),
        (["-n", "2", "--base-url", "http://h", "--playback-speed", "9"], "own server"),
        (["-n", "2", "--playback-speed", "0"], "--playback-speed must be above 0"),
        (["-n", "2", "--playback-speed", "500"], "at most 100"),
        (["-n", "2", "--keep-database", "/nowhere/at/all.db"], "does not exist"),
    ],
)
def test_bad_arguments_exit_2_with_a_message(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["simulate", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err


@pytest.mark.slow
def test_a_server_that_cannot_start_is_reported_with_its_words(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("STUDY_DEFINITION", str(tmp_path / "missing.toml"))
    kept = tmp_path / "kept.db"
    assert main(["simulate", "-n", "1", "--keep-database", str(kept)]) == 2
    err = capsys.readouterr().err
    assert "error: the study server did not start (it exited with 2 while starting):" in err
    assert "missing.toml: no study definition file there" in err
    assert not kept.exists()  # it failed before migrating anything


def test_a_kept_database_must_be_a_new_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    existing = tmp_path / "study.db"
    existing.write_bytes(b"")
    assert main(["simulate", "-n", "1", "--keep-database", str(existing)]) == 2
    assert "exists; name a new file" in capsys.readouterr().err


def test_an_unreachable_or_foreign_server_is_refused(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("STUDY_ADMIN_PASSWORD", ADMIN_PASSWORD)
    nobody = f"http://127.0.0.1:{free_port()}"
    assert main(["simulate", "-n", "2", "--base-url", nobody]) == 2
    assert f"error: no study server answers at {nobody}" in capsys.readouterr().err
    other = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    threading.Thread(target=other.serve_forever, daemon=True).start()
    try:
        url = f"http://127.0.0.1:{other.server_address[1]}"
        assert main(["simulate", "-n", "2", "--base-url", url]) == 2
    finally:
        other.shutdown()
        other.server_close()
    assert f"error: {url} is not a study server (GET /healthz answered 404)" in (
        capsys.readouterr().err
    )
    with pytest.raises(SystemExit) as exit_info:  # argparse: not a number
        main(["simulate", "--participants", "many"])
    assert exit_info.value.code == 2
    assert "invalid int value: 'many'" in capsys.readouterr().err


def test_a_crowd_walks_at_most_concurrency_participants_at_a_time() -> None:
    in_flight: list[int] = [0, 0]  # now, most

    class Counting(Walker):
        async def walk(self) -> ParticipantRun:
            in_flight[0] += 1
            in_flight[1] = max(in_flight[1], in_flight[0])
            await asyncio.sleep(0.01)
            in_flight[0] -= 1
            self.run.finished = "done"
            return self.run

    runs, report = asyncio.run(
        run_crowd(f"http://127.0.0.1:{free_port()}", 7, concurrency=3, walker=Counting)
    )
    assert len(runs) == 7 and report.finished == 7 and in_flight == [0, 3]


def test_a_walker_waits_as_long_as_retry_after_asks() -> None:
    calls: list[float] = []

    async def busy_once(_request: web.Request) -> web.Response:
        calls.append(time.monotonic())
        if len(calls) == 1:
            return web.json_response({"detail": "busy"}, status=429, headers={"Retry-After": "1"})
        return web.json_response({"token": "t"}, status=201)

    async def scenario() -> int:
        app = web.Application()
        app.router.add_post("/api/participants", busy_once)
        runner = web.AppRunner(app)
        await runner.setup()
        port = free_port()
        await web.TCPSite(runner, "127.0.0.1", port).start()
        try:
            async with aiohttp.ClientSession(f"http://127.0.0.1:{port}") as http:
                walker = Walker(http, seed=1)
                await walker.enrol()
                return len(walker.run.requests)
        finally:
            await runner.cleanup()

    assert asyncio.run(scenario()) == 2
    assert calls[1] - calls[0] >= 1.0  # not the walker's own first backoff (0.05-0.15 s)


def _shown(settings: Settings, block: str, target: int, section: int) -> Seen:
    runtime = build_runtime(
        load_definition(SMALL_STUDY), rate_hz=settings.playback_hz, cache_dir=settings.cache_dir
    )
    motion = shown_motion(
        runtime, block=block, target_id=target, planner="straight_line", section=section
    )
    objects = [{"id": i} for i in motion.object_ids]
    state = {"ranking_size": 5, "step": {"section": section}, "trial": {"objects": objects}}
    return Seen(state, motion)


@pytest.mark.parametrize("name", [n for n in observers.OBSERVER_PARAMS if n != "random"])
def test_each_model_observer_ranks_from_what_was_seen(settings: Settings, name: str) -> None:
    seen = _shown(settings, "uncluttered", 2, 2)
    observer = observers.observer_named(name)
    assert observer.sees_motion
    ranker = observer.participant(random.Random(1))
    for _ in range(20):
        ranking = ranker(seen, random.Random(0))
        assert len(ranking) == 5 and len(set(ranking)) == 5
        assert set(ranking) <= set(seen.object_ids)
    with pytest.raises(RuntimeError, match="watches the motion"):
        ranker(Seen(seen.state), random.Random(0))


def test_a_model_participant_ranks_by_their_belief_and_guesses_on_a_lapse(
    settings: Settings,
) -> None:
    seen = _shown(settings, "uncluttered", 2, 2)
    motion = seen.watched()
    evidence = observer_evidence(motion.path, motion.object_positions, model="point_position")
    believed = [motion.object_ids[i] for i in np.argsort(-evidence)]
    sure = ObserverParams(model="point_position", lapse_rate=0.0, temperature=1e-9)
    assert ModelParticipant(sure, random.Random(3))(seen, random.Random(0)) == believed
    people = [ModelParticipant(ObserverParams(), random.Random(seed)) for seed in (1, 1, 2)]
    assert people[0].beta == people[1].beta != people[2].beta  # each their own, from the seed
    guessing = ModelParticipant(ObserverParams(lapse_rate=1.0), random.Random(4))
    firsts = Counter(guessing(seen, random.Random(0))[0] for _ in range(400))
    assert set(firsts) == set(motion.object_ids) and max(firsts.values()) < 130  # ~80 each


def test_a_camera_observer_walks_the_study_over_http(
    served: str,
    settings: Settings,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.setenv("STUDY_ADMIN_PASSWORD", ADMIN_PASSWORD)
    monkeypatch.setenv("STUDY_DEFINITION", str(SMALL_STUDY))
    monkeypatch.setenv("STUDY_CACHE_DIR", str(settings.cache_dir))
    args = ["-n", "2", "--base-url", served, "--observer", "goal_inference_camera"]
    assert main(["simulate", *args]) == 0
    out = capsys.readouterr().out
    assert "(observer goal_inference_camera, seed" in out
    _people, rankings, correct = _stored(settings.database_url)
    _agrees(out, rankings, correct)
