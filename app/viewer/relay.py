"""Same-origin 3D view: viser's own client page and a websocket relay to the internal server.

The participant page embeds `/viewer/{token}` in an iframe. viser's client derives its websocket
URL from the page URL, so it connects back to `/viewer/{token}`; this relay checks the token at
the handshake, echoes the client's `viser-v<version>` subprotocol (browsers refuse otherwise),
and copies frames both ways to `ws://127.0.0.1:<port>/p/{token}`. It also sends the browser the
arm's poses itself, from the player thread through its `ArmStream` (app/viewer/stream.py),
whose id it passes upstream (`?stream=<id>`) so the viewer server can hand it to the view.
"""

from __future__ import annotations

import asyncio
import contextlib
import re
from functools import lru_cache

import websockets
from fastapi import WebSocket, WebSocketDisconnect
from websockets.exceptions import ConnectionClosed

from app.study.definition import ANTIALIAS_CHOICES, DEFAULT_ANTIALIAS
from app.viewer.camera import Camera
from app.viewer.client_bundle import VISER_CLIENT_HTML, viser_client
from app.viewer.stream import STREAM_QUERY, ArmStream, ArmStreams

# viser's client only retries a dropped websocket while document.hasFocus() is true, which is
# false inside an iframe while the participant works in the parent page: make it always true.
# Participants see only the scene: viser's control panel (server URL, scene tree, camera reset)
# and its notices are developer tools, hidden by their test ids (viser is pinned exactly).
HEAD_PATCH = (
    "<script>Document.prototype.hasFocus = function () { return true; };</script>"
    "<style>[data-testid='floating-panel'], .mantine-Notifications-root"
    " { display: none !important; }</style>"
)
CLOSE_UNKNOWN_TOKEN = 4404
# WebGL renderers that draw on the CPU (Chromium's SwiftShader, Mesa's llvmpipe and softpipe,
# Windows' Basic Render Driver): there a multisampled frame of the robot costs about three times
# an unsampled one (0.28 s and 0.09 s in headless Chromium), so viser's three.js renderer is
# asked for a context without multisampling. "auto" tells them from a probe context's renderer
# name (unmasked where the browser allows); the answer is left on window.__viewerSoftwareGL.
ANTIALIAS_PATCH = """<script>(() => {
  const mode = "__MODE__";
  const SOFTWARE = /swiftshader|llvmpipe|softpipe|software|basic render/i;
  const getContext = HTMLCanvasElement.prototype.getContext;
  let software = null;
  const isSoftware = () => {
    if (software !== null) return software;
    software = false;
    try {
      const gl = getContext.call(document.createElement("canvas"), "webgl");
      if (gl) {
        const info = gl.getExtension("WEBGL_debug_renderer_info");
        const name = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
        software = SOFTWARE.test(name);
        const lose = gl.getExtension("WEBGL_lose_context");
        if (lose) lose.loseContext();
      }
    } catch (error) { software = false; }
    window.__viewerSoftwareGL = software;
    return software;
  };
  HTMLCanvasElement.prototype.getContext = function (kind, options, ...rest) {
    if (/^(webgl2?|experimental-webgl)$/.test(kind) && (mode === "never" || isSoftware())) {
      options = Object.assign({}, options, {antialias: false});
    }
    return getContext.call(this, kind, options, ...rest);
  };
})();</script>"""
PRELOAD_URL = re.compile(r"/[A-Za-z0-9._/-]+")  # goes into an attribute: nothing to escape
# A locked camera: viser's camera controls act on pointer drags (any button, one or two touch
# points), the wheel and WASDQE/arrow keys, so those never reach the page's own listeners. viser
# detects a click on an object as pointerdown + pointerup without movement in between, so
# presses and releases still pass; a press that moved more than CLICK_SLOP_PX is cancelled
# (a synthetic pointercancel, which viser's click detection listens for) before its release
# arrives, so a drag never counts as a click. Listeners run first: window, capture phase, and
# this script precedes viser's. The wheel is not cancelled, so it scrolls the study page. The
# server also puts a drifted camera back (app/viewer/server.py).
LOCK_CAMERA_PATCH = """<script>(() => {
  const CLICK_SLOP_PX = 6;
  const CAMERA_KEYS = new Set(["KeyW", "KeyA", "KeyS", "KeyD", "KeyQ", "KeyE",
    "ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight"]);
  const presses = new Map();
  const swallow = (event) => event.stopImmediatePropagation();
  const on = (type, fn, passive = true) =>
    window.addEventListener(type, fn, {capture: true, passive});
  on("pointerdown", (event) => {
    for (const press of presses.values()) press.moved = true;  // two fingers: a gesture
    presses.set(event.pointerId, {x: event.clientX, y: event.clientY, moved: presses.size > 0});
  });
  on("pointermove", (event) => {
    const press = presses.get(event.pointerId);
    if (press === undefined) return;
    const dx = Math.abs(event.clientX - press.x), dy = Math.abs(event.clientY - press.y);
    if (dx > CLICK_SLOP_PX || dy > CLICK_SLOP_PX) press.moved = true;
    swallow(event);
  });
  on("pointerup", (event) => {
    const press = presses.get(event.pointerId);
    presses.delete(event.pointerId);
    if (press === undefined || !press.moved) return;
    event.target.dispatchEvent(new PointerEvent("pointercancel", {
      bubbles: true, pointerId: event.pointerId, pointerType: event.pointerType}));
  });
  on("pointercancel", (event) => { presses.delete(event.pointerId); });
  on("wheel", swallow);
  on("keydown", (event) => { if (CAMERA_KEYS.has(event.code)) swallow(event); });
  on("keyup", (event) => { if (CAMERA_KEYS.has(event.code)) swallow(event); });
  on("gesturestart", (event) => { event.preventDefault(); swallow(event); }, false);
  window.__viewerCameraLocked = true;
})();</script>"""


# Tells the page that holds the view (the participant's page) what it cannot see from outside
# the frame: "drawn" once an animation frame drew the scene (at least SCENE_TRIANGLES
# triangles: the table and its objects, not only the floor grid), and "click" when the
# participant clicks in the view (not a drag), so the page can answer at once. Messages go to
# this origin only. It also gives viser's root element the main landmark (accessibility).
SCENE_TRIANGLES = 200
SIGNALS_PATCH = """<script>(() => {
  const tell = (what) => {
    if (window.parent === window) return;
    try { window.parent.postMessage({studyViewer: what}, location.origin); } catch (e) {}
  };
  let drawn = false, triangles = 0, counting = false;
  const frameDone = () => {
    counting = false;
    if (!drawn && triangles >= __TRIANGLES__) { drawn = true; tell("drawn"); }
    triangles = 0;
  };
  const count = (n) => {
    if (drawn) return;
    triangles += n;
    if (!counting) { counting = true; requestAnimationFrame(frameDone); }
  };
  for (const proto of [window.WebGL2RenderingContext, window.WebGLRenderingContext]) {
    if (!proto) continue;
    for (const [name, at] of [["drawElements", 1], ["drawArrays", 2],
                              ["drawElementsInstanced", 1], ["drawArraysInstanced", 2]]) {
      const original = proto.prototype[name];
      if (!original) continue;
      proto.prototype[name] = function (mode, ...rest) {
        if (mode === 4) count(Math.floor(rest[at - 1] / 3));  // TRIANGLES
        return original.call(this, mode, ...rest);
      };
    }
  }
  const SLOP_PX = 6;
  let down = null;
  window.addEventListener("pointerdown", (e) => { down = {x: e.clientX, y: e.clientY}; },
    {capture: true, passive: true});
  window.addEventListener("pointerup", (e) => {
    if (down && Math.abs(e.clientX - down.x) <= SLOP_PX && Math.abs(e.clientY - down.y) <= SLOP_PX)
      tell("click");
    down = null;
  }, {capture: true, passive: true});
  document.addEventListener("DOMContentLoaded", () => {
    const root = document.getElementById("root");
    if (root) { root.setAttribute("role", "main"); root.setAttribute("aria-label", "3D view"); }
  });
})();</script>""".replace("__TRIANGLES__", str(SCENE_TRIANGLES))


def camera_query(camera: Camera) -> str:
    """The viewer page's query that opens viser's client at this camera (world frame).

    viser's client moves its camera to its initial pose once, when its controls are ready;
    that can come after the server has set the view's camera, which it then undoes. Naming the
    pose in the page's URL makes the initial pose the one wanted (URL parameters win).
    """
    position, look_at = camera.position, camera.look_at
    numbers = [*position, *look_at]
    if len(numbers) != 6 or not all(isinstance(v, int | float) for v in numbers):
        raise ValueError("a camera is a position and a look-at point, 3 numbers each")
    as_text = [",".join(f"{v:.4f}" for v in vector) for vector in (position, look_at)]
    return (
        f"?initialCameraPosition={as_text[0]}&initialCameraLookAt={as_text[1]}"
        "&initialCameraUp=0,0,1"
    )


def viewer_html(
    lock_camera: bool = False, preload: str | None = None, antialias: str = DEFAULT_ANTIALIAS
) -> bytes:
    """viser's client page (app/viewer/client_bundle.py) with HEAD_PATCH (and LOCK_CAMERA_PATCH,
    ANTIALIAS_PATCH) first in <head>.

    `preload` is the URL of the robot's mesh data: the browser fetches it while viser's client
    unpacks and connects (about a second), so the meshes draw as soon as their GLBs arrive.
    `antialias`: "always" keeps viser's multisampling, "never" turns it off, "auto" turns it
    off where the browser renders WebGL in software.
    """
    if preload is not None and not PRELOAD_URL.fullmatch(preload):
        raise ValueError(f"preload must be a same-origin path, got {preload!r}")
    if antialias not in ANTIALIAS_CHOICES:
        raise ValueError(
            f"antialias must be one of {', '.join(ANTIALIAS_CHOICES)}, got {antialias!r}"
        )
    return _patched_client(bool(lock_camera), preload, antialias)


@lru_cache(maxsize=16)
def _patched_client(lock_camera: bool, preload: str | None, antialias: str) -> bytes:
    patch = HEAD_PATCH + SIGNALS_PATCH + (LOCK_CAMERA_PATCH if lock_camera else "")
    if antialias != "always":
        patch += ANTIALIAS_PATCH.replace("__MODE__", antialias)
    if preload is not None:
        # three.js's FileLoader fetches in cors mode with same-origin credentials: a preload
        # with crossorigin="anonymous" is the one its request matches.
        patch += f'<link rel="preload" href="{preload}" as="fetch" crossorigin="anonymous">'
    client = viser_client()
    if client is not None:  # the small page whose script, styles and decoder browsers cache
        return client.page(patch).encode("utf-8")
    html = VISER_CLIENT_HTML.read_text(encoding="utf-8")
    head = html.index("<head>") + len("<head>")
    return (html[:head] + patch + html[head:]).encode("utf-8")


async def relay(websocket: WebSocket, upstream_url: str, streams: ArmStreams | None = None) -> None:
    """Accept the browser websocket and pump frames to and from the internal viser server.

    With `streams`, the browser also gets the arm's poses from this relay's own stream.
    """
    offered = websocket.scope.get("subprotocols") or []
    subprotocol = next((p for p in offered if p.startswith("viser-v")), None)
    if subprotocol is None:
        await websocket.close(code=1002, reason="expected a viser-v<version> subprotocol")
        return
    stream = streams.open() if streams is not None else None
    if stream is not None:
        upstream_url += ("&" if "?" in upstream_url else "?") + f"{STREAM_QUERY}={stream.id}"
    try:
        try:
            upstream = await websockets.connect(
                upstream_url, subprotocols=[subprotocol], max_size=None, compression=None
            )
        except OSError:
            await websocket.close(code=1011, reason="3D server unavailable")
            return
        await websocket.accept(subprotocol=subprotocol)
        await _pump(websocket, upstream, stream)
    finally:
        if stream is not None and streams is not None:
            streams.close(stream)


async def _pump(
    websocket: WebSocket, upstream: websockets.ClientConnection, stream: ArmStream | None
) -> None:
    """Copy frames both ways (and send the stream's) until either side ends."""

    async def browser_to_upstream() -> None:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            data = message.get("bytes")
            await upstream.send(data if data is not None else message.get("text", ""))

    async def upstream_to_browser() -> None:
        async for data in upstream:
            if isinstance(data, bytes):
                await websocket.send_bytes(data)
                if stream is not None and not stream.live:
                    stream.forwarded(data)  # sent: the stream's frames go after this one
            else:
                await websocket.send_text(data)

    tasks = [
        asyncio.create_task(browser_to_upstream()),
        asyncio.create_task(upstream_to_browser()),
    ]
    if stream is not None:
        tasks.append(asyncio.create_task(stream.run(websocket.send_bytes)))
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(
                asyncio.CancelledError, ConnectionClosed, WebSocketDisconnect, RuntimeError, OSError
            ):
                await task
        await upstream.close()
        with contextlib.suppress(RuntimeError, WebSocketDisconnect):
            await websocket.close()
