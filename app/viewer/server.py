"""The internal viser server (127.0.0.1 only): ties each connecting client to a participant.

Browsers never reach it directly: FastAPI relays `/viewer/{token}` to `/p/{token}` here after
checking the token, and this module reads the token back from the websocket request path.
It also reports what participants do in their view: clicks on objects (`on_pick`) and camera
moves (`on_camera`, throttled), and keeps a locked camera at the study viewpoint.

Experimenters' previews and replays (ids from `hub.new_preview_id`) are nobody's views: their
clients get no click targets, report no camera moves or attach events (nothing reaches the
database), and their camera is always free.
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import logging
import threading
import time
from collections.abc import Callable, Coroutine
from concurrent.futures import ThreadPoolExecutor
from typing import Any
from urllib.parse import parse_qs, urlsplit

import numpy as np
import viser

from app.viewer.camera import Camera, Vec3
from app.viewer.hub import PlaybackHub, is_preview_token
from app.viewer.scene import CAMERA_UP, DEFAULT_CAMERA, CameraSpec, RobotAssets, ViserClientView
from app.viewer.stream import STREAM_QUERY, ArmStreams
from app.vocabulary import EventKind

log = logging.getLogger(__name__)

UPSTREAM_PATH_PREFIX = "/p/"
# Key light above and behind the participant's viewpoint, shining toward the world origin.
KEY_LIGHT_POSITION = (3.0, -2.0, 4.0)
# Fill light from the participants' side of the table, level with the arm, shining toward the
# world origin: it lights the faces of the arm and gripper turned toward the participant (the
# key light comes from above and leaves them dark when the arm is seen from below).
FILL_LIGHT_POSITION = (3.0, -0.8, 1.0)
FILL_LIGHT_INTENSITY = 1.2
# Camera reports: at most one per client per interval, plus the pose it came to rest at.
CAMERA_LOG_INTERVAL_S = 0.5
# The close code for a connection to the internal server that names no participant or preview.
CLOSE_NOT_A_VIEWER = 4404
# A locked camera further than this from the viewpoint is put back.
CAMERA_SNAP_TOLERANCE_M = 0.003
CAMERA_SNAP_TOLERANCE_DEG = 0.5
# Poses closer than this count as unchanged (the browser resends on resize, for instance).
CAMERA_SAME_POSE_M = 1e-6

PickCallback = Callable[[str, int], None]  # (token, object id)
CameraCallback = Callable[[str, int, Camera], None]  # (token, client id, its camera)


def client_request_path(server: viser.ViserServer, client: viser.ClientHandle) -> str:
    """The websocket request path a client connected with.

    viser has no public accessor for it; this reads one private attribute, which is why the
    viser version is pinned exactly and a test fails if the attribute moves.
    """
    connection = server._websock_server._live_connections[client.client_id]  # noqa: SLF001
    if connection.request is None:
        raise KeyError(client.client_id)
    return str(connection.request.path)


def refuse_client(server: viser.ViserServer, client: viser.ClientHandle, reason: str) -> None:
    """Close a client's websocket (from any thread): it named no live participant or preview.

    The internal server listens on loopback for the relay; whoever else connects to it there
    is closed as soon as they announce themselves. Private attributes, as above.
    """
    websock = server._websock_server  # noqa: SLF001
    connection = websock._live_connections.get(client.client_id)  # noqa: SLF001
    loop = websock._background_event_loop  # noqa: SLF001
    if connection is not None and loop is not None and not loop.is_closed():
        asyncio.run_coroutine_threadsafe(connection.close(CLOSE_NOT_A_VIEWER, reason), loop)


def stream_id_from_path(path: str) -> str | None:
    """The relay's arm stream named in the path's query (`?stream=<id>`), else None."""
    query = parse_qs(urlsplit(path).query)
    values = query.get(STREAM_QUERY)
    return values[0] if values else None


def token_from_path(path: str) -> str | None:
    """`/p/{token}` (optionally with a query) -> token, else None."""
    path = path.split("?", 1)[0]
    if not path.startswith(UPSTREAM_PATH_PREFIX):
        return None
    token = path[len(UPSTREAM_PATH_PREFIX) :].strip("/")
    return token or None


def configure_lighting(scene: viser.SceneApi) -> None:
    """Plain lights, no environment map and no shadows.

    viser's default image-based lighting and shadow maps kept a software-rendered client busy
    for 7-9 s before its first frame; plain lights draw it in about 2.5 s and look alike.
    """
    scene.configure_environment_map(hdri=None)
    scene.configure_default_lights(enabled=False)
    scene.add_light_hemisphere(
        "/lights/sky", sky_color=(255, 255, 255), ground_color=(110, 100, 90), intensity=1.5
    )
    scene.add_light_directional("/lights/key", intensity=1.5, position=KEY_LIGHT_POSITION)
    scene.add_light_directional(
        "/lights/fill", intensity=FILL_LIGHT_INTENSITY, position=FILL_LIGHT_POSITION
    )


def camera_drifted(wanted: Camera, seen: Camera) -> bool:
    """True if the camera `seen` stands or looks noticeably away from the viewpoint `wanted`."""
    position_error = np.linalg.norm(np.subtract(seen.position, wanted.position))
    seen_axis = np.subtract(seen.look_at, seen.position)
    wanted_axis = np.subtract(wanted.look_at, wanted.position)
    norms = np.linalg.norm(seen_axis) * np.linalg.norm(wanted_axis)
    if norms == 0.0:
        return True
    cosine = np.clip(np.dot(seen_axis, wanted_axis) / norms, -1.0, 1.0)
    return bool(
        position_error > CAMERA_SNAP_TOLERANCE_M
        or np.degrees(np.arccos(cosine)) > CAMERA_SNAP_TOLERANCE_DEG
    )


class CameraThrottle:
    """Passes on one client's camera poses at most once per interval, and always the last one.

    The first change is reported at once; changes within the interval are held back and the
    newest of them is reported when it ends, so the pose the camera came to rest at is never lost.
    """

    def __init__(
        self,
        report: Callable[[Camera], None],
        interval_s: float = CAMERA_LOG_INTERVAL_S,
        *,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._report = report
        self._interval_s = interval_s
        self._clock = clock  # decides "within the interval"; the held pose waits on a timer
        self._lock = threading.Lock()
        self._last_seen: Camera | None = None
        self._last_report_at = -float("inf")
        self._pending: Camera | None = None
        self._timer: threading.Timer | None = None
        self._closed = False

    def update(self, pose: Camera) -> None:
        """A camera message arrived (quick: safe inside viser callbacks)."""
        with self._lock:
            if self._closed or self._same_as_last_seen(pose):
                return
            self._last_seen = pose
            wait = self._last_report_at + self._interval_s - self._clock()
            if wait <= 0 and self._timer is None:
                self._last_report_at = self._clock()
                due: Camera | None = pose
            else:
                self._pending, due = pose, None
                if self._timer is None:
                    self._timer = threading.Timer(max(wait, 0.0), self._flush)
                    self._timer.daemon = True
                    self._timer.start()
        if due is not None:
            self._report(due)

    @property
    def pending(self) -> Camera | None:
        """The pose held back for the end of the interval, if any."""
        with self._lock:
            return self._pending

    def close(self) -> None:
        """The client is gone: report the pose held back now, then nothing more."""
        with self._lock:
            self._closed = True
            if self._timer is not None:
                self._timer.cancel()
                self._timer = None
            pose, self._pending = self._pending, None
        if pose is not None:
            self._report(pose)

    def _same_as_last_seen(self, pose: Camera) -> bool:
        last = self._last_seen
        if last is None:
            return False
        return bool(
            np.allclose(
                (pose.position, pose.look_at),
                (last.position, last.look_at),
                rtol=0.0,
                atol=CAMERA_SAME_POSE_M,
            )
        )

    def _flush(self) -> None:
        with self._lock:
            self._timer = None
            pose, self._pending = self._pending, None
            if pose is None or self._closed:
                return
            self._last_report_at = self._clock()
        self._report(pose)


class ViewerServer:
    """Owns the viser server and attaches every connecting client to the participant's hub entry."""

    def __init__(
        self,
        *,
        host: str,
        port: int,
        hub: PlaybackHub,
        assets: RobotAssets,
        on_viewer_event: Callable[[str, EventKind, int], None] | None = None,
        camera: CameraSpec = DEFAULT_CAMERA,
        on_pick: PickCallback | None = None,
        on_camera: CameraCallback | None = None,
    ) -> None:
        self._hub = hub
        self._assets = assets
        self._on_viewer_event = on_viewer_event
        self._camera = camera
        self._on_pick = on_pick
        self._on_camera = on_camera
        self._views: dict[int, tuple[str, ViserClientView, CameraThrottle]] = {}
        # The relays' arm streams: a client that names one gets its poses through it.
        self.streams = ArmStreams()
        self._lock = threading.Lock()
        # Pick and camera callbacks may write to the database: run them in order on one worker
        # thread, never on viser's event loop or thread pool.
        self._events = ThreadPoolExecutor(max_workers=1, thread_name_prefix="viewer-events")
        # viser prints its own URL banner; browsers must not use that port, so keep it quiet.
        with contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.scene.world_axes.visible = False
        configure_lighting(self.server.scene)
        self._set_initial_camera()
        log.info("internal 3D server on %s:%d (reached only through /viewer)", host, self.port)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    @property
    def port(self) -> int:
        return self.server.get_port()

    @property
    def assets(self) -> RobotAssets:
        """The robot every client gets (its mesh data is served by /viewer/assets)."""
        return self._assets

    @property
    def camera(self) -> CameraSpec:
        """The study viewpoint; `allow_control` decides which viewer page to serve."""
        return self._camera

    def _set_initial_camera(self) -> None:
        # Sent to every client before its first frame, so views open at the viewpoint.
        initial = self.server.initial_camera
        initial.position = self._camera.camera.position
        initial.look_at = self._camera.camera.look_at
        initial.up = CAMERA_UP

    def _connect(self, client: viser.ClientHandle) -> None:
        # Runs on viser's thread pool after the client's first camera message.
        try:
            path = client_request_path(self.server, client)
        except KeyError:
            log.warning("viewer client %s vanished before it could be attached", client.client_id)
            return
        token = token_from_path(path)
        stream = self.streams.get(stream_id_from_path(path))
        snapshot = self._hub.snapshot(token) if token else None
        if token is None or snapshot is None:
            log.warning("viewer client %s has no known participant: closed", client.client_id)
            refuse_client(self.server, client, "no such participant")
            return
        preview = is_preview_token(token)
        if preview:
            camera = CameraSpec(self._camera.camera, allow_control=True)
            view = ViserClientView(client, self._assets, camera=camera, on_pick=None, stream=stream)
        else:
            view = ViserClientView(
                client,
                self._assets,
                camera=self._camera,
                on_pick=self._pick_reporter(token),
                stream=stream,
            )
        view_state, pose = snapshot
        if view_state.camera is not None:  # the block's (a replay's: the participant's) camera
            view.set_camera(view_state.camera)  # from the start, before the scene is laid out
        view.build(view_state.layout, pose)
        throttle = CameraThrottle(
            _ignore_camera if preview else self._camera_reporter(token, client.client_id)
        )
        if not preview:
            client.camera.on_update(self._camera_handler(view, throttle))
        with self._lock:
            self._views[client.client_id] = (token, view, throttle)
        self._hub.attach(token, view)
        if self._on_viewer_event and not preview:
            self._on_viewer_event(token, EventKind.VIEWER_ATTACHED, client.client_id)

    def _pick_reporter(self, token: str) -> Callable[[int], None] | None:
        on_pick = self._on_pick
        if on_pick is None:
            return None
        return lambda object_id: self._submit(on_pick, token, object_id)

    def _camera_reporter(self, token: str, client_id: int) -> Callable[[Camera], None]:
        def report(camera: Camera) -> None:
            if self._on_camera is not None:
                self._submit(self._on_camera, token, client_id, camera)

        return report

    def _camera_handler(
        self, view: ViserClientView, throttle: CameraThrottle
    ) -> Callable[[viser.CameraHandle], Coroutine[Any, Any, None]]:
        locked = not self._camera.allow_control

        async def on_update(camera: viser.CameraHandle) -> None:
            # On viser's event loop, in message order: only quick work here.
            seen = Camera(_vec3(camera.position), _vec3(camera.look_at))
            throttle.update(seen)
            if locked and camera_drifted(view.camera.camera, seen):
                view.reset_camera()

        return on_update

    def _submit(self, fn: Callable[..., None], *args: Any) -> None:
        def call() -> None:
            try:
                fn(*args)
            except Exception:
                log.exception("viewer callback failed")

        try:
            self._events.submit(call)
        except RuntimeError:  # shutting down
            pass

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            entry = self._views.pop(client.client_id, None)
        if entry is None:
            return
        token, view, throttle = entry
        throttle.close()
        self._hub.detach(view)
        if self._on_viewer_event and not is_preview_token(token):
            self._on_viewer_event(token, EventKind.VIEWER_DETACHED, client.client_id)

    def stop(self) -> None:
        self.server.stop()
        self._events.shutdown(wait=True)


def _ignore_camera(_camera: Camera) -> None:
    """Previews' camera moves are nobody's: not reported."""


def _vec3(values: Any) -> Vec3:
    x, y, z = (float(v) for v in values)
    return (x, y, z)
