"""Viewer benchmark: scene bytes per client, server CPU with N live viewers, time to first frame.

Starts `python -m app serve` on a scratch database, then
1. one scripted viser client (app/simulate/viewer_client.py) counts the bytes it receives until its
   scene is complete;
2. N scripted clients watch all three sections of their own participant at the same time,
   while the server process's CPU time is read from /proc;
3. headless Chromium (if /usr/bin/chromium exists) opens a participant page and times how long
   until the robot's red is on screen.

    .venv/bin/python bench/viewer.py [--viewers 10] [--browser-runs 3]
"""

from __future__ import annotations

import argparse
import asyncio
import io
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Run as a script, this file's folder comes first on the path, where bench/http.py would hide
# the standard library's http (which httpx imports).
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
sys.path.insert(0, str(ROOT))

import httpx  # noqa: E402
import numpy as np  # noqa: E402

from app.simulate import viewer_client  # noqa: E402
from app.simulate.bot import ANSWERS_BEFORE_PLAY, advance_to_first_play  # noqa: E402
from app.simulate.chromium import CHROMIUM, CHROMIUM_ARGS  # noqa: E402
from app.simulate.server import free_port  # noqa: E402

QUIET_S = 1.5  # no message for this long: the scene is complete
POLL_S = 0.5  # state polling of the scripted viewers (the page polls at 0.4 s)


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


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


def start_server(workdir: Path) -> tuple[subprocess.Popen[bytes], str]:
    port = free_port()
    env = os.environ | {
        "STUDY_DATABASE_URL": f"sqlite:///{workdir / 'study.db'}",
        "STUDY_ADMIN_PASSWORD": "bench",
        "STUDY_PORT": str(port),
        "STUDY_CACHE_DIR": str(ROOT / "data" / "cache"),
    }
    proc = subprocess.Popen(
        [sys.executable, "-m", "app", "serve"],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    base = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 180
    while True:
        try:
            if httpx.get(f"{base}/openapi.json", timeout=1).status_code == 200:
                return proc, base
        except httpx.HTTPError:
            pass
        if time.monotonic() > deadline or proc.poll() is not None:
            raise SystemExit("server did not start")
        time.sleep(0.2)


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


async def watch_all(base: str, http: httpx.AsyncClient, n: int, pid: int) -> dict[str, float]:
    tokens = [await ready_participant(http) for _ in range(n)]
    sockets = [
        await viewer_client.connect(base.replace("http", "ws") + f"/viewer/{t}") for t in tokens
    ]
    arrivals: list[list[float]] = [[] for _ in range(n)]

    async def drain(i: int) -> None:
        try:
            async for _ in sockets[i]:
                arrivals[i].append(time.perf_counter())
        except Exception:
            return

    drains = [asyncio.create_task(drain(i)) for i in range(n)]

    async def states() -> list[dict]:
        responses = await asyncio.gather(*(http.get(f"/api/participants/{t}") for t in tokens))
        return [r.json() for r in responses]

    while any(s["viewers"] == 0 for s in await states()):
        await asyncio.sleep(0.1)
    await asyncio.sleep(QUIET_S)
    busy_cpu = busy_wall = 0.0
    rates: list[float] = []
    for section in (1, 2, 3):
        before = [st["step"]["index"] for st in await states()]
        cpu0, wall0 = cpu_seconds(pid), time.perf_counter()
        await asyncio.gather(
            *(
                http.post(f"/api/participants/{t}/play", json={"trial": 0, "section": section})
                for t in tokens
            )
        )
        while any(
            st["step"]["index"] == index for st, index in zip(await states(), before, strict=True)
        ):
            await asyncio.sleep(POLL_S)
        busy_cpu += cpu_seconds(pid) - cpu0
        busy_wall += time.perf_counter() - wall0
        for times in arrivals:
            played = [t for t in times if t >= wall0]
            if len(played) > 1:
                rates.append((len(played) - 1) / (played[-1] - played[0]))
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
    for ws in sockets:
        await ws.close()
    for task in drains:
        task.cancel()
    return {
        "cpu_percent_of_one_core": 100 * busy_cpu / busy_wall,
        "playing_seconds": busy_wall,
        "frames_per_viewer_per_second": sum(rates) / len(rates),
        "slowest_viewer_frames_per_second": min(rates),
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


async def protocol_figures(base: str, pid: int, viewers: int) -> None:
    async with httpx.AsyncClient(base_url=base, timeout=30) as http:
        total, seconds = await scene_bytes(base, http)
        # The robot's mesh data is not among them: one HTTP asset per browser (bench/meshes.py).
        print(f"scene bytes per client (robot GLB headers, table, objects): {total / 1e6:.3f} MB")
        print(f"  received in {seconds:.2f} s over loopback")
        figures = await watch_all(base, http, viewers, pid)
        print(
            f"{viewers} simultaneous viewers playing: server CPU "
            f"{figures['cpu_percent_of_one_core']:.1f}% of one core over "
            f"{figures['playing_seconds']:.1f} s; "
            f"{figures['frames_per_viewer_per_second']:.1f} frames/s per viewer during motion "
            f"(slowest {figures['slowest_viewer_frames_per_second']:.1f})"
        )


def run(args: argparse.Namespace) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        proc, base = start_server(Path(tmp))
        try:
            asyncio.run(protocol_figures(base, proc.pid, args.viewers))
            if args.browser_runs and CHROMIUM.exists():
                times = first_frame_seconds(base, args.browser_runs)
                shown = ", ".join(f"{t:.2f}" for t in times)
                print(f"time to first robot frame (headless Chromium, software GL): {shown} s")
        finally:
            proc.terminate()
            proc.wait(timeout=10)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--viewers", type=int, default=10)
    parser.add_argument("--browser-runs", type=int, default=3)
    run(parser.parse_args())


if __name__ == "__main__":
    main()
