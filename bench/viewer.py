"""Viewer benchmark: scene bytes per client, server CPU with N live viewers, time to first frame.

Starts `python -m app serve` on a scratch database (a fresh one for every viewer count), then
1. one scripted viser client (tests/support/viewer_client.py) counts the bytes it receives until its
   scene is complete;
2. N scripted clients watch sections 1-3 of their own participant's first motion at the same
   time, while the server process's CPU time is read from /proc and each client counts the
   frames that move the arm. "While playing" is the part of each section in which every
   viewer's arm moves (from STEADY_MARGIN_S after the last viewer's first frame to
   STEADY_MARGIN_S before the first viewer's last); "whole sections" run from the play
   requests to the last frame, so they also hold the requests and the milestones (and, after
   the practice motion's last section, the next block's table for the participants whose next
   block differs). The benchmark sends no request in either window; the CPU of every other
   process on the machine is printed beside it;
3. headless Chromium (if /usr/bin/chromium exists) opens a participant page and times how long
   until the robot's red is on screen.

    .venv/bin/python bench/viewer.py [--viewers 1 10 50 100] [--browser-runs 3] [--py-spy DIR]
        [--processes 1 2] [--proxy] [--database sqlite|postgresql]

`--processes 2` runs two server processes on one PostgreSQL database behind Debian's nginx with
the repository's configuration (deploy/nginx-scale.conf, tests/support/proxy.py): every viewer
and its participant's requests reach the process its token hashes to. The server CPU is the
processes' sum, nginx's (master and workers) is printed apart. `--proxy` puts nginx in front of
a single process too. PostgreSQL: STUDY_BENCH_POSTGRES_URL, else STUDY_TEST_POSTGRES_URL (the
database is emptied).

`--py-spy DIR` records the server with py-spy while the viewers watch (DIR/viewers-N.txt, raw
collapsed stacks; DIR/viewers-N-app-K.txt per process with several) and prints where its busy
time went.
"""

from __future__ import annotations

import argparse
import asyncio
import collections
import contextlib
import io
import itertools
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Run as a script, this file's folder comes first on the path, where bench/http.py would hide
# the standard library's http (which httpx imports).
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
sys.path.insert(0, str(ROOT))

import httpx  # noqa: E402
import numpy as np  # noqa: E402

from app.simulate.server import ServerProcess  # noqa: E402
from bench.processes import (  # noqa: E402
    add_scale_options,
    check_scale_options,
    cpu_seconds,
    tree_cpu_seconds,
)
from bench.scratch_db import fresh_database  # noqa: E402
from tests.support import viewer_client  # noqa: E402
from tests.support.bot import ANSWERS_BEFORE_PLAY, advance_to_first_play  # noqa: E402
from tests.support.chromium import CHROMIUM, CHROMIUM_ARGS  # noqa: E402
from tests.support.proxy import ProxyUnavailable, ScaledOut  # noqa: E402

QUIET_S = 1.5  # no message for this long: the scene is complete
SECTION_QUIET_S = 0.5  # no frame for this long after a play: the section has ended
CPU_SAMPLE_S = 0.05  # the server's CPU time is read this often
POSE = "SetOrientationMessage"  # a frame holding one is a frame of the arm's motion
# While playing: from this long after every viewer's first frame of a section to this long
# before the first viewer's last (the play requests and the milestones are outside).
STEADY_MARGIN_S = 0.1
STEADY_MIN_S = 0.3  # a section whose viewers all move for less is left out of "while playing"


BEFORE_THE_FIRST_MOTION = tuple(ANSWERS_BEFORE_PLAY.values())  # steps 0, 1 and 2, in order


async def ready_participant(http: httpx.AsyncClient) -> str:
    """Enrol and answer consent, check and instructions: the next step is the first motion."""
    token = (await http.post("/api/participants", json={})).json()["token"]
    for step, value in enumerate(BEFORE_THE_FIRST_MOTION):
        response = await http.post(
            f"/api/participants/{token}/answers", json={"step": step, "value": value}
        )
        response.raise_for_status()
    return token


def server_env(database_url: str) -> dict[str, str]:
    return {
        "STUDY_DATABASE_URL": database_url,
        "STUDY_ADMIN_PASSWORD": "bench",
        "STUDY_CACHE_DIR": str(ROOT / "data" / "cache"),
        "STUDY_ENROL_RATE_PER_MINUTE": "0",  # one address enrols every viewer's participant
    }


async def scene_bytes(base: str, http: httpx.AsyncClient) -> tuple[int, float]:
    token = await ready_participant(http)
    t0 = time.perf_counter()
    ws = await viewer_client.connect(base.replace("http", "ws") + f"/viewer/{token}")
    total, last = 0, time.perf_counter()
    try:
        while True:
            try:
                total += len(await asyncio.wait_for(ws.recv(), QUIET_S))
                last = time.perf_counter()
            except TimeoutError:
                break
    finally:
        await ws.close()
    return total, last - t0


def machine_busy_seconds() -> float:
    """CPU seconds all cores spent busy since boot (/proc/stat)."""
    fields = [int(v) for v in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    idle = fields[3] + fields[4]  # idle, iowait
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")


# Wall time; CPU seconds of the server processes, of this benchmark (its clients), of nginx
# (0 without it), of every other process.
Reading = tuple[float, float, float, float, float]
Cpu = tuple[float, float, float, float]


@dataclass(frozen=True)
class Watched:
    """The processes whose CPU is read: the servers (summed) and nginx, if in front."""

    servers: tuple[int, ...]
    nginx: int | None = None


def cpu_at(samples: list[Reading], t: float) -> Cpu:
    """(servers, benchmark, nginx, everything else) CPU seconds at wall time `t`, interpolated."""
    for (t0, *c0), (t1, *c1) in itertools.pairwise(samples):
        if t0 <= t <= t1:
            f = 0.0 if t1 == t0 else (t - t0) / (t1 - t0)
            server, mine, nginx, other = (a + (b - a) * f for a, b in zip(c0, c1, strict=True))
            return server, mine, nginx, other
    _, server, mine, nginx, other = samples[-1] if t > samples[-1][0] else samples[0]
    return server, mine, nginx, other


async def sample_cpu(watched: Watched, samples: list[Reading]) -> None:
    while True:
        server = sum(map(cpu_seconds, watched.servers))
        mine = cpu_seconds(os.getpid())
        nginx = tree_cpu_seconds(watched.nginx) if watched.nginx is not None else 0.0
        other = machine_busy_seconds() - server - mine - nginx
        samples.append((time.perf_counter(), server, mine, nginx, other))
        await asyncio.sleep(CPU_SAMPLE_S)


def start_py_spy(pid: int, out: Path) -> subprocess.Popen[bytes]:
    py_spy = shutil.which("py-spy") or str(Path(sys.executable).with_name("py-spy"))
    command = [py_spy, "record", "--pid", str(pid), "--format", "raw", "--threads", "--nonblocking"]
    return subprocess.Popen(
        [*command, "--rate", "250", "--output", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def stop_py_spy(proc: subprocess.Popen[bytes]) -> None:
    proc.send_signal(signal.SIGINT)  # py-spy writes its file when interrupted
    proc.wait(timeout=60)


# Where a busy sample of the server was, by the first of these frames on its stack.
PROFILE_PARTS = (
    ("HTTP requests (play, rankings, states)", "RequestResponseCycle.run_asgi"),
    ("milestones: storage, then the next view", "PlaybackHub._deliver_milestones"),
    ("player thread: hub tick, set_arm", "PlaybackHub._run"),
    ("viser's event loop (per-viewer buffers, serialisation, websocket)", "_background_worker"),
    ("viser's thread pool (scene builds)", "_worker (concurrent/futures/thread.py"),
    ("uvicorn's event loop: the viewers' websockets (relay, arm streams)", "Server.run"),
)


# Frames on every stack of a thread (its start, the event loop's run): not worth listing.
PROFILE_PLUMBING = (
    "threading.py",
    "<frozen runpy>",
    "asyncio/runners.py",
    "asyncio/base_events.py",
    "uvicorn/main.py",
    "uvicorn/server.py",
    "uvicorn/_compat.py",
    "app/__main__.py",
    "concurrent/futures/thread.py",
)


def profile_summary(path: Path, top: int = 20) -> str:
    """Shares of the server's busy samples: by part of the server, then by function (own time,
    and time inside it with its callees), from py-spy's raw (collapsed stacks) output."""
    stacks: list[tuple[list[str], int]] = []
    for line in path.read_text().splitlines():
        frames, _, count = line.rpartition(" ")
        if frames:
            stacks.append((frames.split(";"), int(count)))
    total = sum(count for _, count in stacks) or 1
    parts: collections.Counter[str] = collections.Counter()
    own: collections.Counter[str] = collections.Counter()
    inside: collections.Counter[str] = collections.Counter()
    for frames, count in stacks:
        stack = ";".join(frames)
        part = next((name for name, mark in PROFILE_PARTS if mark in stack), "other")
        parts[part] += count
        own[frames[-1]] += count
        for frame in set(frames[1:]):
            if not any(mark in frame for mark in PROFILE_PLUMBING):
                inside[frame] += count
    lines = [f"  {total} busy samples of the server; by part:"]
    lines += [f"    {100 * c / total:5.1f}%  {name}" for name, c in parts.most_common()]
    lines.append("  own time:")
    lines += [f"    {100 * c / total:5.1f}%  {name}" for name, c in own.most_common(top)]
    lines.append("  inside (with callees):")
    lines += [f"    {100 * c / total:5.1f}%  {name}" for name, c in inside.most_common(top)]
    return "\n".join(lines)


async def watch_all(
    base: str, http: httpx.AsyncClient, n: int, watched: Watched, profiles: list[Path]
) -> dict[str, float]:
    """N viewers, each of their own participant, watch sections 1-3 of the first motion.

    The server's CPU is counted from the play requests to the last frame of the section, a
    window in which the benchmark sends no request (the end of a section is seen from the
    frames, and the participants' states are asked only afterwards). Frames/s count the frames
    that move the arm, from each viewer's first of a section to its last. `profiles`: a py-spy
    output per server process, or none.
    """
    tokens = [await ready_participant(http) for _ in range(n)]
    sockets = [
        await viewer_client.connect(base.replace("http", "ws") + f"/viewer/{t}") for t in tokens
    ]
    arrivals: list[list[float]] = [[] for _ in range(n)]

    async def drain(i: int) -> None:
        # Counted: the frames that pose the arm (not the table shown after a section, say).
        try:
            async for frame in sockets[i]:
                at = time.perf_counter()
                if any(m.get("type") == POSE for m in viewer_client.decode_frame(frame)):
                    arrivals[i].append(at)
        except Exception:
            return

    drains = [asyncio.create_task(drain(i)) for i in range(n)]

    served_by: collections.Counter[str] = collections.Counter()

    async def states() -> list[dict]:
        responses = await asyncio.gather(*(http.get(f"/api/participants/{t}") for t in tokens))
        served_by.clear()
        served_by.update(r.headers.get("X-Study-Process", "?") for r in responses)
        return [r.json() for r in responses]

    while any(s["viewers"] == 0 for s in await states()):
        await asyncio.sleep(0.1)
    await asyncio.sleep(QUIET_S)
    samples: list[Reading] = []
    sampler = asyncio.create_task(sample_cpu(watched, samples))
    spies = [start_py_spy(pid, out) for pid, out in zip(watched.servers, profiles, strict=False)]
    if spies:
        await asyncio.sleep(1.0)  # py-spy attaches
    busy_cpu = busy_wall = 0.0  # whole sections: from the play requests to the last frame
    steady_cpu = steady_bench = steady_nginx = steady_other = steady_wall = 0.0  # arms moving
    steady_frames = 0
    rates: list[float] = []  # frames/s of each viewer and section, while every arm moves
    section_rates: list[float] = []  # the same from each viewer's first frame to its last
    for section in (1, 2, 3):
        before = [st["step"]["index"] for st in await states()]
        wall0 = time.perf_counter()
        await asyncio.gather(
            *(
                http.post(f"/api/participants/{t}/play", json={"trial": 0, "section": section})
                for t in tokens
            )
        )
        while True:
            now = time.perf_counter()
            lasts = [times[-1] if times else 0.0 for times in arrivals]
            if all(wall0 <= last < now - SECTION_QUIET_S for last in lasts):
                advanced = [st["step"]["index"] for st in await states()]
                if all(a != b for a, b in zip(advanced, before, strict=True)):
                    break
            await asyncio.sleep(0.1)
        end = max(lasts)
        busy_cpu += cpu_at(samples, end)[0] - cpu_at(samples, wall0)[0]
        busy_wall += end - wall0
        played = [[t for t in times if t >= wall0] for times in arrivals]
        for times in played:
            if len(times) > 1:
                section_rates.append((len(times) - 1) / (times[-1] - times[0]))
        start = max(times[0] for times in played) + STEADY_MARGIN_S
        stop = min(times[-1] for times in played) - STEADY_MARGIN_S
        if stop - start >= STEADY_MIN_S:
            (server0, bench0, nginx0, other0) = cpu_at(samples, start)
            (server1, bench1, nginx1, other1) = cpu_at(samples, stop)
            steady_cpu += server1 - server0
            steady_bench += bench1 - bench0
            steady_nginx += nginx1 - nginx0
            steady_other += other1 - other0
            steady_wall += stop - start
            counts = [sum(start <= t <= stop for t in times) for times in played]
            steady_frames += sum(counts)
            rates += [count / (stop - start) for count in counts]
        if section < 3:
            await asyncio.gather(
                *(
                    http.post(
                        f"/api/participants/{t}/rankings",
                        json={"trial": 0, "section": section, "ranking": [1, 2, 3, 4, 5]},
                    )
                    for t in tokens
                )
            )
    for spy in spies:
        stop_py_spy(spy)
    sampler.cancel()
    for ws in sockets:
        await ws.close()
    for task in drains:
        task.cancel()
    steady_wall = steady_wall or float("nan")  # sections too short to have a steady part
    return {
        "cpu_percent_of_one_core": 100 * steady_cpu / steady_wall,
        "other_processes_percent": 100 * steady_other / steady_wall,
        "benchmark_percent": 100 * steady_bench / steady_wall,
        "nginx_percent": 100 * steady_nginx / steady_wall if watched.nginx else float("nan"),
        "viewers_per_process": dict(sorted(served_by.items())),
        "cpu_us_per_frame": 1e6 * steady_cpu / max(steady_frames, 1),
        "section_cpu_percent_of_one_core": 100 * busy_cpu / busy_wall,
        "playing_seconds": busy_wall,
        "frames_per_viewer_per_second": sum(rates) / len(rates) if rates else float("nan"),
        "slowest_viewer_frames_per_second": min(rates, default=float("nan")),
        "section_frames_per_second": sum(section_rates) / len(section_rates),
    }


def _ready(base: str) -> str:
    """ready_participant for the synchronous browser part."""
    with httpx.Client(base_url=base, timeout=30) as http:
        token = http.post("/api/participants", json={}).json()["token"]
        advance_to_first_play(http, token)
        return token


def first_frame_seconds(base: str, runs: int) -> list[float]:
    from PIL import Image
    from playwright.sync_api import sync_playwright

    results = []
    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS
        )
        for _ in range(runs):
            token = _ready(base)
            context = browser.new_context(viewport={"width": 1280, "height": 800})
            page = context.new_page()
            t0 = time.perf_counter()
            page.goto(f"{base}/study/{token}")
            frame = page.locator("#viewer")
            while time.perf_counter() - t0 < 60:
                image = Image.open(io.BytesIO(frame.screenshot())).convert("RGB")
                rgb = np.asarray(image.resize((160, 100)), dtype=int)
                red = ((rgb[..., 0] > 150) & (rgb[..., 1] < 80) & (rgb[..., 2] < 80)).sum()
                if red > 40:  # Baxter's red arm links are drawn
                    # An upper bound: the frame was on screen when this screenshot returned.
                    results.append(time.perf_counter() - t0)
                    break
                time.sleep(0.05)
            context.close()
        browser.close()
    return results


async def protocol_figures(base: str, watched: Watched, viewers: int, profiles: list[Path]) -> dict:
    async with httpx.AsyncClient(base_url=base, timeout=60) as http:
        if viewers == 0:
            total, seconds = await scene_bytes(base, http)
            # The robot's mesh data is not among them: one HTTP asset per browser.
            print(f"scene bytes per client (GLB headers, table, objects): {total / 1e6:.3f} MB")
            print(f"  received in {seconds:.2f} s over loopback")
            return {}
        return await watch_all(base, http, viewers, watched, profiles)


@contextlib.contextmanager
def serving(
    database: str, scratch: Path, processes: int, proxy: bool
) -> Iterator[tuple[str, Watched]]:
    """The study on a fresh database: one process alone, or `processes` behind nginx."""
    url = fresh_database(database, scratch / "study.db")
    if url is None:
        raise SystemExit("--database postgresql: set STUDY_BENCH_POSTGRES_URL")
    env = server_env(url)
    if processes == 1 and not proxy:
        with ServerProcess(env) as server:
            assert server.process is not None
            yield server.base_url, Watched((server.process.pid,))
        return
    with ScaledOut(env, processes) as scaled:
        pids = tuple(s.process.pid for s in scaled.servers if s.process is not None)
        assert scaled.proxy.process is not None
        yield scaled.base_url, Watched(pids, scaled.proxy.process.pid)


def setup_name(processes: int, proxy: bool, database: str) -> str:
    where = "alone" if processes == 1 and not proxy else "behind nginx"
    return f"{processes} process{'es' if processes > 1 else ''} {where}, {database}"


def run(args: argparse.Namespace) -> None:
    rows = []
    for processes in args.processes:
        setup = setup_name(processes, args.proxy, args.database)
        print(f"\n## {setup}")
        for i, viewers in enumerate([0, *args.viewers]):
            with (
                tempfile.TemporaryDirectory() as tmp,
                serving(args.database, Path(tmp), processes, args.proxy) as (base, watched),
            ):
                profiles: list[Path] = []
                if args.py_spy is not None and viewers:
                    args.py_spy.mkdir(parents=True, exist_ok=True)
                    names = [""] if processes == 1 else [f"-app-{k + 1}" for k in range(processes)]
                    profiles = [args.py_spy / f"viewers-{viewers}{name}.txt" for name in names]
                figures = asyncio.run(protocol_figures(base, watched, viewers, profiles))
                if figures:
                    rows.append((setup, viewers, figures))
                    if len(rows) == 1:
                        print(TABLE_HEAD)
                    print(table_row(setup, viewers, figures), flush=True)
                for profile in profiles:
                    print(f"profile {profile.name}:\n{profile_summary(profile)}", flush=True)
                last = i == len(args.viewers)
                if last and args.browser_runs and CHROMIUM.exists():
                    times = first_frame_seconds(base, args.browser_runs)
                    shown = ", ".join(f"{t:.2f}" for t in times)
                    print(f"time to first robot frame (headless Chromium, software GL): {shown} s")
    print("\n" + TABLE_HEAD)
    for setup, viewers, figures in rows:
        print(table_row(setup, viewers, figures))


TABLE_HEAD = (
    "| setup | viewers (per process) | server CPU while playing, % of one core | % per viewer"
    " | frames/s each (slowest) | server CPU per frame sent (% of a core per viewer at 30/s)"
    " | whole sections with play requests and milestones: server CPU, % of one core"
    " (frames/s each) | nginx, % of a core | the benchmark's clients / other processes,"
    " % of a core |"
    "\n|---|---|---|---|---|---|---|---|---|"
)


def table_row(setup: str, viewers: int, f: dict) -> str:
    cpu, per_frame = f["cpu_percent_of_one_core"], f["cpu_us_per_frame"]
    rate, slowest = f["frames_per_viewer_per_second"], f["slowest_viewer_frames_per_second"]
    section = f"{f['section_cpu_percent_of_one_core']:.1f} ({f['section_frames_per_second']:.1f})"
    split = f["viewers_per_process"]
    shown = f"{viewers} ({' + '.join(map(str, split.values()))})" if len(split) > 1 else viewers
    nginx = "" if math.isnan(f["nginx_percent"]) else f"{f['nginx_percent']:.1f}"
    return (
        f"| {setup} | {shown} | {cpu:.1f} | {cpu / viewers:.2f} | {rate:.1f} ({slowest:.1f})"
        f" | {per_frame:.0f} µs ({per_frame * 30 / 1e4:.2f}) | {section} | {nginx}"
        f" | {f['benchmark_percent']:.0f} / {f['other_processes_percent']:.0f} |"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--viewers",
        type=int,
        nargs="+",
        default=[10],
        help="viewer counts, each on a fresh server process (e.g. --viewers 1 10 50 100)",
    )
    parser.add_argument("--browser-runs", type=int, default=3)
    add_scale_options(parser)
    parser.add_argument("--database", choices=["sqlite", "postgresql"], default="sqlite")
    parser.add_argument(
        "--py-spy",
        type=Path,
        metavar="DIR",
        help="record the server with py-spy while the viewers watch: DIR/viewers-N.txt",
    )
    args = parser.parse_args()
    if any(n < 1 for n in args.viewers):
        parser.error("--viewers takes counts of at least 1")
    check_scale_options(parser, args)
    if args.database == "sqlite" and (args.proxy or max(args.processes) > 1):
        parser.error("several processes (and the proxy) need --database postgresql")
    try:
        run(args)
    except ProxyUnavailable as exc:
        raise SystemExit(f"the proxy did not start: {exc}") from exc


if __name__ == "__main__":
    main()
