"""`python -m app simulate`: simulated participants take the study through its HTTP API.

Each one enrols from the study's signed `simulated=` link (kind "simulated": counted apart from
live participants, left out of the analysis, deleted all at once on the dashboard), consents,
passes the browser check, plays and ranks every section (as the chosen observer ranks, see
app/simulate/observers.py), answers the questions and reaches the completion code, with the
page's requests, polling and retries (app/simulate/walker.py). A section held for the 3D view
gets a scripted viewer, as the page's iframe would attach.

Without a base URL the command serves the study itself: `python -m app serve` in a child
process on a free port, on a new SQLite database in a temporary folder (removed afterwards
unless `--keep-database` names where to keep it), fast playback, no 3D views needed. With one
it needs the server's admin password (STUDY_ADMIN_PASSWORD): the summary reads each simulated
participant's stored schedule and rankings from the admin API, and so do observers that watch
the motion, which also need the server to run the local study definition (same hash).
"""

from __future__ import annotations

import asyncio
import base64
import secrets
import signal
import sys
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO
from urllib.parse import urlsplit

import aiohttp

from app.core.config import Settings
from app.simulate.crowd import CrowdReport, run_crowd
from app.simulate.observers import Observer, Seen, observer_named, shown_motion
from app.simulate.server import ServerProcess
from app.simulate.summary import accuracy_rows, accuracy_table
from app.simulate.walker import PAGE_POLL_S, GaveUp, ParticipantRun, Walker, expect_status
from app.vocabulary import duration_words

if TYPE_CHECKING:
    from app.study.runtime import StudyRuntime

MAX_PARTICIPANTS = 100_000
DEFAULT_CONCURRENCY = 20  # 2 cores: 40 at once took 31 s, 10 at a time 53 s (default study)
OWN_PLAYBACK_SPEED = 50.0  # the own server plays sections this much faster than real time
# How often a participant polls while a section plays: as the page against a server started
# elsewhere; faster against the own server, whose sections play in a fraction of a second.
OWN_POLL_S = 0.1
MAX_PLAYBACK_SPEED = 100.0  # STUDY_PLAYBACK_SPEED's limit
PREFLIGHT_TIMEOUT_S = 10.0
SERVER_LOG_LINES = 15  # of a server that did not start, shown with the error
ERRORS_SHOWN = 5
PROGRESS_WIDTH = 30
PROGRESS_EVERY_S = 0.1  # the bar on a terminal
PLAIN_PROGRESS_EVERY_S = 5.0  # a line on a log or pipe (a participant's polls are the ticks)


class Refused(Exception):
    """The simulation cannot run as asked (the message says why); no participant was enrolled."""


@dataclass(frozen=True)
class Plan:
    """A checked simulation request."""

    participants: int
    base_url: str | None  # None: serve the study in a child process
    seed: int
    concurrency: int
    observer: Observer
    keep_database: Path | None
    playback_speed: float


def plan(
    *,
    participants: int,
    base_url: str | None = None,
    seed: int | None = None,
    concurrency: int | None = None,
    observer: str = "random",
    keep_database: Path | None = None,
    playback_speed: float | None = None,
) -> Plan:
    """The request checked (Refused with the reason); a missing seed is drawn at random."""
    if not 1 <= participants <= MAX_PARTICIPANTS:
        raise Refused(f"--participants must be from 1 to {MAX_PARTICIPANTS}, got {participants}")
    if concurrency is not None and not 1 <= concurrency <= MAX_PARTICIPANTS:
        raise Refused(f"--concurrency must be from 1 to {MAX_PARTICIPANTS}, got {concurrency}")
    try:
        chosen = observer_named(observer)
    except ValueError as exc:
        raise Refused(str(exc)) from None
    if base_url is not None:
        base_url = _checked_base_url(base_url)
        if keep_database is not None:
            raise Refused("--keep-database is for the command's own server; with --base-url the "
                          "participants are stored in that server's database")  # fmt: skip
        if playback_speed is not None:
            raise Refused("--playback-speed is for the command's own server; a server started "
                          "elsewhere plays at its own STUDY_PLAYBACK_SPEED")  # fmt: skip
    speed = OWN_PLAYBACK_SPEED if playback_speed is None else playback_speed
    if not 0 < speed <= MAX_PLAYBACK_SPEED:
        raise Refused(f"--playback-speed must be above 0 and at most {MAX_PLAYBACK_SPEED:g}")
    if keep_database is not None:
        keep_database = keep_database.resolve()
        if keep_database.exists():
            raise Refused(f"--keep-database: {keep_database} exists; name a new file")
        if not keep_database.parent.is_dir():
            raise Refused(f"--keep-database: the folder {keep_database.parent} does not exist")
    return Plan(
        participants=participants,
        base_url=base_url,
        seed=secrets.randbelow(2**31) if seed is None else seed,
        concurrency=min(participants, concurrency or DEFAULT_CONCURRENCY),
        observer=chosen,
        keep_database=keep_database,
        playback_speed=speed,
    )


def _checked_base_url(url: str) -> str:
    parts = urlsplit(url.strip())
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise Refused(
            f"--base-url must be an http(s) URL such as http://127.0.0.1:8000, got {url!r}"
        )
    try:
        parts.port  # noqa: B018 (parsing the port raises for a bad one)
    except ValueError:
        raise Refused(f"--base-url has an invalid port: {url!r}") from None
    if parts.username is not None or parts.password is not None:
        raise Refused("--base-url carries no user or password (the admin password comes from "
                      "STUDY_ADMIN_PASSWORD)")  # fmt: skip
    if parts.path not in ("", "/") or parts.query or parts.fragment:
        raise Refused(f"--base-url is the server's root (scheme, host and port only), got {url!r}")
    return f"{parts.scheme}://{parts.netloc}"


def basic_auth(user: str, password: str) -> dict[str, str]:
    """The HTTP Basic header of the admin API."""
    token = base64.b64encode(f"{user}:{password}".encode()).decode("ascii")
    return {"Authorization": f"Basic {token}"}


class Tally:
    """The crowd's progress, drawn on a stream (a bar on a terminal, a line every few seconds
    elsewhere), and the stored records of the participants who finished."""

    def __init__(
        self, n: int, stream: TextIO, *, clock: Callable[[], float] = time.perf_counter
    ) -> None:
        self.n = n
        self.stream = stream
        self.clock = clock
        self.live = stream.isatty()
        self.every_s = PROGRESS_EVERY_S if self.live else PLAIN_PROGRESS_EVERY_S
        self.steps: dict[int, tuple[int, int]] = {}  # walker -> (steps done, steps in all)
        self.done = 0
        self.failed = 0
        self.records: list[dict[str, Any]] = []
        self.started = clock()
        self._drawn = self.started

    def step(self, walker: Walker, progress: dict[str, int]) -> None:
        self.steps[id(walker)] = (int(progress["done"]), int(progress["total"]))
        self._draw()

    def finished(self, run: ParticipantRun) -> None:
        if run.error is None and run.finished:
            self.done += 1
        else:
            self.failed += 1
        self._draw(line=self.live)

    def line(self) -> str:
        total = max((t for _, t in self.steps.values()), default=0) * self.n
        fraction = sum(d for d, _ in self.steps.values()) / total if total else 0.0
        filled = round(PROGRESS_WIDTH * fraction)
        return (
            f"simulating [{'#' * filled}{'-' * (PROGRESS_WIDTH - filled)}] {fraction:4.0%}  "
            f"{self.done}/{self.n} done, {self.failed} failed  "
            f"{self.clock() - self.started:6.1f} s"
        )

    def _draw(self, *, line: bool = False) -> None:
        """The bar redrawn in place on a terminal; elsewhere a new line (no carriage returns
        in a log) at most every PLAIN_PROGRESS_EVERY_S."""
        now = self.clock()
        if not (line or now - self._drawn >= self.every_s):
            return
        self.stream.write("\r" + self.line() if self.live else self.line() + "\n")
        self.stream.flush()
        self._drawn = now

    def close(self) -> None:
        self.stream.write("\r" + self.line() + "\n" if self.live else self.line() + "\n")
        self.stream.flush()


class SimulatedParticipant(Walker):
    """A walker who ranks as an observer, reports to the tally and reads what was stored."""

    def __init__(
        self,
        http: aiohttp.ClientSession,
        *,
        observer: Observer,
        admin: Mapping[str, str],
        runtime: StudyRuntime | None,
        tally: Tally,
        **options: Any,
    ) -> None:
        super().__init__(http, attach_viewer=True, **options)
        self.observer = observer
        self.ranker = observer.participant(self.rng)  # this person's own parameters
        self.admin = admin
        self.runtime = runtime
        self.tally = tally
        self.schedule: dict[int, dict[str, Any]] = {}  # trial position -> stored trial

    async def state(self) -> dict[str, Any]:
        state = await super().state()
        self.tally.step(self, state["progress"])
        return state

    async def stored(self) -> dict[str, Any]:
        """This participant as the server stored them (the admin API's record)."""
        assert self.run.token is not None
        path = f"/api/admin/participants/{self.run.token}"
        response = await self.request("record", "GET", path, headers=self.admin)
        expect_status(response, 200)
        return dict(response.json())

    async def enrol(self) -> None:
        await super().enrol()
        if self.observer.sees_motion:  # which motion each trial shows: the stored schedule
            self.schedule = {t["position"]: t for t in (await self.stored())["trials"]}

    async def ranking_for(self, state: dict[str, Any]) -> list[int]:
        motion = None
        if self.observer.sees_motion:
            assert self.runtime is not None
            trial = self.schedule[state["step"]["trial"]]
            motion = shown_motion(
                self.runtime,
                block=trial["block"],
                target_id=trial["target_id"],
                planner=trial["planner"],
                section=state["step"]["section"],
            )
        return self.ranker(Seen(state, motion), self.rng)

    async def walk(self) -> ParticipantRun:
        run = await super().walk()
        if run.error is None and run.finished:
            try:
                self.tally.records.append(await self.stored())
            except (GaveUp, AssertionError) as exc:
                run.error = f"reading the stored participant: {exc}"
        self.tally.finished(run)
        return run


@dataclass
class Outcome:
    """What a simulation did."""

    base_url: str
    runs: list[ParticipantRun]
    report: CrowdReport
    records: list[dict[str, Any]] = field(default_factory=list)


async def _preflight(
    base_url: str, *, admin: Mapping[str, str], study_hash: str | None
) -> Preflight:
    """Refused unless a study server answers at base_url, takes the admin password and (when
    `study_hash` is given) serves that study; the signed link parameter of simulated
    participants and the server's playback. Reads only: nobody is enrolled."""
    timeout = aiohttp.ClientTimeout(total=PREFLIGHT_TIMEOUT_S)
    async with aiohttp.ClientSession(base_url, timeout=timeout) as http:
        try:
            async with http.get("/healthz") as response:
                status = response.status
                health = await response.json(content_type=None) if status in (200, 503) else None
            async with http.get("/api/admin/study/signed-links", headers=admin) as response:
                admin_status = response.status
                links = await response.json(content_type=None) if admin_status == 200 else {}
            playback: dict[str, Any] = {}
            if admin_status == 200:
                async with http.get("/api/admin/study/playback", headers=admin) as response:
                    if response.status == 200:  # an older server has no such call
                        playback = await response.json(content_type=None)
        except (TimeoutError, aiohttp.ClientError, ValueError) as exc:
            reason = str(exc) or type(exc).__name__
            raise Refused(f"no study server answers at {base_url} ({reason})") from None
    if not isinstance(health, dict) or "database" not in health:
        raise Refused(f"{base_url} is not a study server (GET /healthz answered {status})")
    if status != 200:
        raise Refused(f"the study server at {base_url} cannot read its database now (/healthz: "
                      f"{health['database']}); try again later")  # fmt: skip
    if admin_status == 401:
        raise Refused(f"the study server at {base_url} refused the admin password: set "
                      "STUDY_ADMIN_PASSWORD to its dashboard password")  # fmt: skip
    if admin_status != 200:
        raise Refused(f"the study server at {base_url} answered {admin_status} to the admin API")
    if study_hash is not None:
        served = health.get("study_hash")
        if served != study_hash:
            seen = f"study {served[:12]}" if served else "no study hash (an older version)"
            raise Refused(
                f"the server at {base_url} runs another study ({seen}) than the local "
                f"definition ({study_hash[:12]}, STUDY_DEFINITION); the observer plans the "
                "motions it watches from the local definition: point STUDY_DEFINITION at the "
                "server's definition file"
            )
    return Preflight(simulated_link=dict(links["simulated"]), playback=playback)


@dataclass(frozen=True)
class Preflight:
    """What the server said before anyone enrolled."""

    simulated_link: dict[str, str]
    playback: Mapping[str, Any]  # /api/admin/study/playback; empty from an older server


def timing_note(the_plan: Plan, playback: Mapping[str, Any]) -> str:
    """How fast the server plays and how long the crowd will take at least: participants go
    in waves of --concurrency, each wave as long as one participant's motion at that speed."""
    if not playback:
        return "The server does not say its playback speed (an older version).\n"
    speed = float(playback["playback_speed"])
    each = float(playback["seconds_per_participant"])
    waves = -(-the_plan.participants // the_plan.concurrency)
    where = "STUDY_PLAYBACK_SPEED" if the_plan.base_url else "--playback-speed"
    return (
        f"The server plays sections at {speed:g} x real time ({where}): each participant "
        f"watches {duration_words(each)} of motion ({duration_words(playback['motion_seconds'])}"
        f" at real time); {the_plan.participants} participants, {the_plan.concurrency} at a "
        f"time: at least {duration_words(waves * each)} (the motion alone; requests add to it).\n"
    )


async def simulate(
    the_plan: Plan,
    base_url: str,
    *,
    admin_password: str,
    runtime: StudyRuntime | None,
    progress: TextIO,
) -> Outcome:
    """Check the server (Refused), then walk the plan's participants through it."""
    admin = basic_auth("admin", admin_password)
    study_hash = runtime.definition.hash if runtime is not None else None
    checked = await _preflight(base_url, admin=admin, study_hash=study_hash)
    progress.write(timing_note(the_plan, checked.playback))
    progress.flush()
    tally = Tally(the_plan.participants, progress)

    def participant(http: aiohttp.ClientSession, **options: Any) -> Walker:
        return SimulatedParticipant(
            http, observer=the_plan.observer, admin=admin, runtime=runtime, tally=tally, **options
        )

    try:
        runs, report = await run_crowd(
            base_url,
            the_plan.participants,
            url_params=lambda _index: dict(checked.simulated_link),
            seed=the_plan.seed,
            poll_s=PAGE_POLL_S if the_plan.base_url else OWN_POLL_S,
            concurrency=the_plan.concurrency,
            walker=participant,
        )
    finally:
        tally.close()
    return Outcome(base_url=base_url, runs=runs, report=report, records=tally.records)


@contextmanager
def own_server(
    the_plan: Plan, settings: Settings, *, progress: TextIO
) -> Iterator[tuple[str, str, Path]]:
    """Serve the study in a child process on a new database; (base URL, admin password,
    database file). The server stops at the end, and the database goes unless kept."""
    password = secrets.token_urlsafe(16)
    with tempfile.TemporaryDirectory(prefix="study-simulate-") as folder:
        database = the_plan.keep_database or Path(folder) / "study.db"
        log = Path(folder) / "server.log"
        env = {
            "STUDY_DATABASE_URL": f"sqlite:///{database}",
            "STUDY_ADMIN_PASSWORD": password,
            "STUDY_CACHE_DIR": str(settings.cache_dir.resolve()),  # the child runs elsewhere
            "STUDY_PLAYBACK_SPEED": str(the_plan.playback_speed),
            "STUDY_VIEWER_ENABLED": "false",
            "STUDY_REQUIRE_VIEWER": "false",
            "STUDY_ENROL_RATE_PER_MINUTE": "0",  # every participant comes from this machine
            "STUDY_REQUIRE_EXTERNAL_ID": "",
            "STUDY_PUBLIC_URL": "",
            "STUDY_SQLITE_SYNCHRONOUS": "normal",  # a scratch database
        }
        if settings.definition is not None:
            env["STUDY_DEFINITION"] = str(settings.definition.resolve())
        server = ServerProcess(env, log_path=log)
        progress.write("starting the study server (python -m app serve) ...\n")
        progress.flush()
        try:
            server.start()
        except RuntimeError as exc:
            code = server.process.poll() if server.process else None
            server.kill()
            why = f"it exited with {code} while starting" if code is not None else str(exc)
            lines = log.read_text(errors="replace").splitlines()[-SERVER_LOG_LINES:]
            tail = "".join(f"\n  | {line}" for line in lines)
            raise Refused(f"the study server did not start ({why}):{tail}") from None
        try:
            yield server.base_url, password, database
        finally:
            server.stop()


def run(
    the_plan: Plan,
    *,
    settings: Settings,
    admin_password: str | None,
    out: TextIO | None = None,
    progress: TextIO | None = None,
) -> int:
    """The whole command: 0 when every participant finished, 1 when some did not (the summary
    says why); Refused before anyone is enrolled. Prints to stdout, the progress to stderr."""
    out = out or sys.stdout
    progress = progress or sys.stderr
    with _terminate_as_interrupt():  # so a killed command still stops its server
        return _run(the_plan, settings=settings, admin_password=admin_password, out=out,
                    progress=progress)  # fmt: skip


@contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt (as Ctrl-C does) while the command runs."""

    def interrupt(_signum: int, _frame: object) -> None:
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, interrupt)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run(
    the_plan: Plan,
    *,
    settings: Settings,
    admin_password: str | None,
    out: TextIO,
    progress: TextIO,
) -> int:
    runtime = None
    if the_plan.observer.sees_motion:
        from app.study.definition_loader import load_definition
        from app.study.runtime import build_runtime

        definition = load_definition(settings.definition)
        runtime = build_runtime(
            definition, rate_hz=settings.playback_hz, cache_dir=settings.cache_dir
        )
    started = time.perf_counter()
    if the_plan.base_url is None:
        with own_server(the_plan, settings, progress=progress) as (base_url, password, database):
            outcome = asyncio.run(
                simulate(
                    the_plan, base_url, admin_password=password, runtime=runtime, progress=progress
                )
            )
        kept = (
            f"The database is kept at {database}."
            if the_plan.keep_database
            else "The server's database was removed (--keep-database PATH keeps it)."
        )
    else:
        if not admin_password:
            raise Refused(
                "set STUDY_ADMIN_PASSWORD to the server's dashboard password: the summary reads "
                "each simulated participant's stored rankings through the admin API"
            )
        outcome = asyncio.run(
            simulate(
                the_plan,
                the_plan.base_url,
                admin_password=admin_password,
                runtime=runtime,
                progress=progress,
            )
        )
        kept = (
            "They stay in that server's database as kind simulated (out of the analysis); "
            "Study → Delete simulated removes them all."
        )
    out.write(summary_text(the_plan, outcome, time.perf_counter() - started) + kept + "\n")
    out.flush()
    return 0 if all(r.error is None and r.finished for r in outcome.runs) else 1


def summary_text(the_plan: Plan, outcome: Outcome, seconds: float) -> str:
    """The one-screen summary: who finished, the requests, top-1 accuracy, failures."""
    report = outcome.report
    failed = [run for run in outcome.runs if run.error is not None or not run.finished]
    lines = [
        f"Simulated {report.participants} participants at {outcome.base_url} "
        f"(observer {the_plan.observer.name}, seed {the_plan.seed}, "
        f"{the_plan.concurrency} at a time) in {report.seconds:.1f} s ({seconds:.1f} s in all): "
        f"{report.participants - len(failed)} completed, {len(failed)} failed.",
        f"Requests: {report.requests} ({report.requests_per_s:.0f}/s), {report.status_5xx} 5xx, "
        f"{report.no_response} without response; submissions p50 {report.submit_p50_ms:.0f} ms, "
        f"p99 {report.submit_p99_ms:.0f} ms.",
    ]
    rows = accuracy_rows(outcome.records)
    if rows:
        rankings = sum(row.rankings for row in rows)
        lines += [
            "",
            f"Top-1 accuracy of the {rankings} stored rankings of the "
            f"{len(outcome.records)} who completed (practice left out):",
            accuracy_table(rows),
        ]
    if failed:
        lines += ["", "Failures:"]
        for error, n in Counter(run.error or "did not finish" for run in failed).most_common(
            ERRORS_SHOWN
        ):
            lines.append(f"  {n} x {error}")
    return "\n".join(lines) + "\n\n"
