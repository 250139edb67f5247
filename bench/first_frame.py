"""Where a participant's first robot frame goes: bytes on the wire and a timeline in Chromium.

Starts `python -m app serve` (the default study, on a scratch database) behind a small TCP proxy
that counts every byte each way, then opens participant pages in headless Chromium (Debian's,
software WebGL) with a script in the viewer frame that records, against the page's navigation
start:

- the viewer page arriving, viser's client (its script, styles and zstd decoder, cached assets)
  fetched, and viser's app starting (its WebGL context);
- the websocket connecting and every batch of scene messages the page receives, with the kind
  of messages in it (the robot's meshes are `GlbMessage`s);
- the robot's mesh data fetched over HTTP (when the viewer serves it as a cached asset);
- time spent compiling and linking shaders, and main-thread tasks over 50 ms;
- every frame drawn, with its triangles: the first robot frame is the first frame with more
  than ROBOT_SEEN of the triangles of the settled scene, the whole robot the first with at
  least ROBOT_COMPLETE of them (the robot is nearly all of the scene's triangles). Times are
  when the frame's draw calls were issued; software GL finishes the pixels later, which shows
  as the main thread's next animation frame (other work on the thread delays it too).

A cold run opens a fresh browser profile; a warm run opens another participant in the same
profile (what a participant reloading the page, or a lab computer's next participant, gets).

    .venv/bin/python bench/first_frame.py [--runs 3] [--warm-runs 1]
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Run as a script, this file's folder comes first on the path, where bench/http.py would hide
# the standard library's http (which httpx imports).
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
sys.path.insert(0, str(ROOT))

import argparse  # noqa: E402
import asyncio  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402

import httpx  # noqa: E402

from app.simulate.server import ServerProcess, free_port  # noqa: E402
from tests.support.chromium import CHROMIUM, CHROMIUM_ARGS  # noqa: E402

VIEWPORT = {"width": 1280, "height": 800}
ROBOT_SEEN = 0.05  # fraction of the settled frame's triangles: some robot mesh is drawn
ROBOT_COMPLETE = 0.97  # ... every robot mesh is drawn
SETTLE_S = 2.0  # no new scene batch and no new triangle count for this long: the scene is done
MIN_ROBOT_TRIANGLES = 10_000  # the robot has tens of thousands; the table and objects a few
RUN_TIMEOUT_S = 90.0
POLL_S = 0.25
BEFORE_THE_FIRST_MOTION = ({"agree": True}, {"webgl": True, "width": 1400, "height": 900}, {})

# Runs in every frame before its own scripts; records only in the viewer frame.
PROBE = """(() => {
  if (!location.pathname.startsWith("/viewer/")) return;
  const now = () => performance.timeOrigin + performance.now();
  const ff = window.__ff = {batches: [], frames: [], shader: [], longtasks: [],
    glContextAt: null, connectedAt: null};
  const Base = window.Worker;  // viser's websocket lives in a worker; its batches come here
  window.Worker = class extends Base {
    constructor(...args) {
      super(...args);
      this.addEventListener("message", (event) => {
        const data = event.data;
        if (data && data.type === "connected") ff.connectedAt = now();
        if (!data || data.type !== "message_batch") return;
        const types = {};
        for (const m of data.messages) types[m.type] = (types[m.type] || 0) + 1;
        ff.batches.push({t: now(), n: data.messages.length, types});
      });
    }
  };
  const getContext = HTMLCanvasElement.prototype.getContext;
  HTMLCanvasElement.prototype.getContext = function (kind, ...rest) {
    if (ff.glContextAt === null && /webgl/.test(kind)) ff.glContextAt = now();
    return getContext.call(this, kind, ...rest);
  };
  let frame = null;
  // A frame is done at the next animation frame: after its draws and whatever waited on them.
  const tick = () => {
    if (frame !== null) frame.done = now();
    frame = null;
    requestAnimationFrame(tick);
  };
  requestAnimationFrame(tick);
  const drawn = (triangles) => {
    const t = now();
    if (frame === null) {
      frame = {start: t, end: t, triangles: 0, draws: 0};
      ff.frames.push(frame);
    }
    frame.end = t; frame.triangles += triangles; frame.draws += 1;
  };
  const SHADER_CALLS = ["compileShader", "linkProgram", "getProgramParameter",
    "getShaderParameter", "getProgramInfoLog", "getShaderInfoLog"];
  for (const proto of [WebGL2RenderingContext.prototype, WebGLRenderingContext.prototype]) {
    for (const name of SHADER_CALLS) {
      const call = proto[name];
      proto[name] = function (...args) {
        const t = performance.now();
        try { return call.apply(this, args); } finally {
          const ms = performance.now() - t;
          if (ms > 0.05) ff.shader.push({t: performance.timeOrigin + t, ms});
        }
      };
    }
    for (const [name, at] of [["drawElements", 1], ["drawArrays", 2],
                              ["drawElementsInstanced", 1], ["drawArraysInstanced", 2]]) {
      const call = proto[name];
      if (!call) continue;
      proto[name] = function (...args) {
        const instances = name.endsWith("Instanced") ? args[args.length - 1] : 1;
        if (args[0] === this.TRIANGLES) drawn((args[at] / 3) * instances);
        return call.apply(this, args);
      };
    }
  }
  new PerformanceObserver((list) => {
    for (const e of list.getEntries())
      ff.longtasks.push({t: performance.timeOrigin + e.startTime, ms: e.duration});
  }).observe({type: "longtask", buffered: true});
})();"""

COLLECT = """() => {
  const ff = window.__ff;
  const nav = performance.getEntriesByType("navigation")[0];
  const resources = performance.getEntriesByType("resource").map((r) => ({
    name: r.name, start: performance.timeOrigin + r.startTime,
    end: performance.timeOrigin + r.responseEnd, transfer: r.transferSize,
    body: r.encodedBodySize, decoded: r.decodedBodySize}));
  return {ff, resources, origin: performance.timeOrigin,
    htmlEnd: performance.timeOrigin + nav.responseEnd, htmlTransfer: nav.transferSize,
    domReady: performance.timeOrigin + nav.domContentLoadedEventEnd};
}"""


# --- the byte-counting proxy ---------------------------------------------------------------------
@dataclass
class Connection:
    first_request: str = ""
    websocket: bool = False
    up: int = 0
    down: int = 0
    counted_up: int = 0  # what earlier reports took (browsers keep HTTP connections open)
    counted_down: int = 0


@dataclass
class CountingProxy:
    """A TCP proxy on 127.0.0.1 that counts the bytes of every connection, each way."""

    target_port: int
    port: int = field(default_factory=free_port)
    connections: list[Connection] = field(default_factory=list)

    def start(self) -> None:
        self._loop = asyncio.new_event_loop()
        ready = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(ready,), daemon=True)
        self._thread.start()
        ready.wait(10)

    def _run(self, ready: threading.Event) -> None:
        asyncio.set_event_loop(self._loop)
        self._server = self._loop.run_until_complete(
            asyncio.start_server(self._handle, "127.0.0.1", self.port)
        )
        ready.set()
        self._loop.run_forever()

    def stop(self) -> None:
        self._loop.call_soon_threadsafe(self._server.close)
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(10)

    def reset(self) -> list[Connection]:
        """Bytes since the last reset, per connection (the last reset's are not counted again)."""
        since = []
        for c in self.connections:
            since.append(
                Connection(
                    c.first_request, c.websocket, c.up - c.counted_up, c.down - c.counted_down
                )
            )
            c.counted_up, c.counted_down = c.up, c.down
        return since

    async def _handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        connection = Connection()
        self.connections.append(connection)
        up_reader, up_writer = await asyncio.open_connection("127.0.0.1", self.target_port)

        async def pump(src: asyncio.StreamReader, dst: asyncio.StreamWriter, down: bool) -> None:
            try:
                while data := await src.read(65536):
                    if down:
                        connection.down += len(data)
                    else:
                        if not connection.first_request:
                            head = data.split(b"\r\n\r\n", 1)[0].decode("latin-1")
                            connection.first_request = head.split("\r\n", 1)[0]
                            connection.websocket = "upgrade: websocket" in head.lower()
                        connection.up += len(data)
                    dst.write(data)
                    await dst.drain()
            except (ConnectionError, asyncio.CancelledError):
                pass
            finally:
                dst.close()

        await asyncio.gather(pump(reader, up_writer, False), pump(up_reader, writer, True))


# --- one participant page ------------------------------------------------------------------------
def ready_participant(base: str) -> str:
    """Enrol and answer consent, check and instructions: the page shows the first motion."""
    with httpx.Client(base_url=base, timeout=30) as http:
        token = str(http.post("/api/participants", json={}).json()["token"])
        for step, value in enumerate(BEFORE_THE_FIRST_MOTION):
            body = {"step": step, "value": value}
            http.post(f"/api/participants/{token}/answers", json=body).raise_for_status()
        return token


def settled(record: dict) -> bool:
    ff = record["ff"]
    if not ff or not ff["batches"] or not ff["frames"]:
        return False
    last_change = ff["batches"][-1]["t"]
    frames = ff["frames"]
    final = frames[-1]["triangles"]
    for frame in reversed(frames):
        if frame["triangles"] != final:
            last_change = max(last_change, frame["end"])
            break
    newest = max(frames[-1]["end"], ff["batches"][-1]["t"])
    return final >= MIN_ROBOT_TRIANGLES and newest - last_change > SETTLE_S * 1000


def open_viewer(context, base: str) -> tuple[dict, float]:  # type: ignore[no-untyped-def]
    """Open one participant's page; the viewer's record and the page's navigation start."""
    token = ready_participant(base)
    page = context.new_page()
    page.goto(f"{base}/study/{token}")
    origin = float(page.evaluate("performance.timeOrigin"))
    frame = page.frame_locator("#viewer")
    deadline = time.monotonic() + RUN_TIMEOUT_S
    record: dict = {}
    while time.monotonic() < deadline:
        time.sleep(POLL_S)
        record = frame.locator("body").evaluate(COLLECT)
        if settled(record):
            break
    else:
        raise RuntimeError("the viewer did not settle")
    page.close()
    return record, origin


def timeline(record: dict, origin: float) -> dict[str, float]:
    """Milestones in seconds from the page's navigation start, and durations in seconds."""
    ff = record["ff"]
    frames = ff["frames"]
    # The settled scene's triangles: the most common count of the last frames (viser renders on
    # demand; now and then a frame holds two renders, or a helper pass of a few triangles).
    final = statistics.mode(f["triangles"] for f in frames[-5:])
    first_seen = next(f for f in frames if f["triangles"] > ROBOT_SEEN * final)
    complete = next(f for f in frames if f["triangles"] >= ROBOT_COMPLETE * final)
    glb_batches = [b for b in ff["batches"] if "GlbMessage" in b["types"]]
    robot_batch = glb_batches[-1]["t"] if glb_batches else float("nan")
    assets = [r for r in record["resources"] if "/viewer/assets/baxter-" in r["name"]]
    client = [r for r in record["resources"] if "/viewer/assets/viser-" in r["name"]]

    def s(t: float) -> float:
        return (t - origin) / 1000.0

    def shader_s(until: float) -> float:
        return sum(x["ms"] for x in ff["shader"] if x["t"] <= until) / 1000.0

    def busy_s(since: float, until: float) -> float:
        return sum(x["ms"] for x in ff["longtasks"] if since <= x["t"] <= until) / 1000.0

    return {
        "viewer_html": s(record["htmlEnd"]),
        "app_started": s(ff["glContextAt"]),
        "ws_connected": s(ff["connectedAt"]),
        "first_batch": s(ff["batches"][0]["t"]),
        "robot_batch": s(robot_batch),
        "asset_fetched": s(max(r["end"] for r in assets)) if assets else float("nan"),
        "client_fetched": s(max(r["end"] for r in client)) if client else float("nan"),
        "first_robot_frame": s(first_seen["end"]),
        "robot_complete": s(complete["end"]),
        "robot_frame_done": s(complete.get("done", complete["end"])),
        "shader_s": shader_s(complete["end"]),
        "busy_after_robot_batch_s": busy_s(robot_batch, complete["end"]),
        "robot_triangles": float(final),
        "asset_transfer": float(sum(r["transfer"] for r in assets)),
        "client_transfer": float(sum(r["transfer"] for r in client)),
        "html_transfer": float(record["htmlTransfer"]),
    }


def wire(connections: list) -> dict[str, int]:
    ws = [c for c in connections if c.websocket and c.first_request.startswith("GET /viewer/")]
    http = [c for c in connections if not c.websocket]
    return {
        "websocket_down": sum(c.down for c in ws),
        "http_down": sum(c.down for c in http),
        "total_down": sum(c.down for c in connections),
        "total_up": sum(c.up for c in connections),
    }


MILESTONES = (
    ("viewer_html", "viewer page received"),
    ("client_fetched", "viser's client fetched (script, styles)"),
    ("app_started", "viser's app started (WebGL context)"),
    ("ws_connected", "websocket connected"),
    ("first_batch", "first scene batch"),
    ("robot_batch", "robot meshes (GlbMessage) received"),
    ("asset_fetched", "robot mesh data fetched (HTTP)"),
    ("first_robot_frame", "first robot frame (draw calls issued)"),
    ("robot_complete", "whole robot drawn (draw calls issued)"),
    ("robot_frame_done", "next animation frame after it"),
)


def report(label: str, runs: list[tuple[dict[str, float], dict[str, int]]]) -> None:
    def median(key: str, source: int = 0) -> float:
        return statistics.median(run[source][key] for run in runs)  # type: ignore[literal-required]

    print(f"\n{label} ({len(runs)} run{'s' if len(runs) > 1 else ''}, medians)")
    for key, text in MILESTONES:
        values = ", ".join(f"{run[0][key]:.2f}" for run in runs)
        print(f"  {text:<42} {median(key):6.2f} s   ({values})")
    print(f"  {'shader compile + link (until whole robot)':<42} {median('shader_s'):6.2f} s")
    print(
        f"  {'main-thread tasks > 50 ms after the meshes':<42} "
        f"{median('busy_after_robot_batch_s'):6.2f} s"
    )
    print(f"  {'triangles drawn per settled frame':<42} {median('robot_triangles'):8,.0f}")
    print("  bytes on the wire, server to browser:")
    print(f"    {'websocket (scene messages)':<40} {median('websocket_down', 1) / 1e6:7.3f} MB")
    print(f"    {'HTTP (pages, scripts, assets)':<40} {median('http_down', 1) / 1e6:7.3f} MB")
    print(f"      {'of which the viewer page':<38} {median('html_transfer') / 1e6:7.3f} MB")
    print(f"      {'of which the robot mesh asset':<38} {median('asset_transfer') / 1e6:7.3f} MB")
    print(f"      {'of which viser client assets':<38} {median('client_transfer') / 1e6:7.3f} MB")
    print(f"    {'total':<40} {median('total_down', 1) / 1e6:7.3f} MB")


def run(args: argparse.Namespace) -> None:
    from playwright.sync_api import sync_playwright

    if not CHROMIUM.exists():
        raise SystemExit(f"{CHROMIUM} is missing (apt-get install chromium)")
    with tempfile.TemporaryDirectory(prefix="first-frame-") as scratch:
        env = {
            "STUDY_DATABASE_URL": f"sqlite:///{Path(scratch) / 'study.db'}",
            "STUDY_ADMIN_PASSWORD": "bench",
            "STUDY_CACHE_DIR": str(ROOT / "data" / "cache"),
        }
        with ServerProcess(env) as server, sync_playwright() as p:
            proxy = CountingProxy(server.port)
            proxy.start()
            base = f"http://127.0.0.1:{proxy.port}"
            browser = p.chromium.launch(
                executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS
            )
            try:
                cold, warm = [], []
                for _ in range(args.runs):
                    context = browser.new_context(viewport=VIEWPORT)
                    context.add_init_script(PROBE)
                    proxy.reset()
                    record, origin = open_viewer(context, base)
                    cold.append((timeline(record, origin), wire(proxy.reset())))
                    if args.dump:
                        args.dump.write_text(json.dumps({"origin": origin, **record}))
                    for _ in range(args.warm_runs):
                        record, origin = open_viewer(context, base)
                        warm.append((timeline(record, origin), wire(proxy.reset())))
                    context.close()
            finally:
                browser.close()
                proxy.stop()
    print("participant page of the first motion, localhost, headless Chromium (software GL)")
    print("times from the page's navigation start")
    report("cold: new browser profile", cold)
    if warm:
        report("warm: another participant in the same browser", warm)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="cold runs (fresh browser profiles)")
    parser.add_argument(
        "--warm-runs", type=int, default=1, help="warm runs after each cold one (same profile)"
    )
    parser.add_argument(
        "--dump", type=Path, help="write the last cold run's raw record (JSON) to this file"
    )
    run(parser.parse_args())


if __name__ == "__main__":
    main()
