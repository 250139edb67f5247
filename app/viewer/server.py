"""The internal viser server (127.0.0.1 only): ties each connecting client to a participant.

Browsers never reach it directly: FastAPI relays `/viewer/{token}` to `/p/{token}` here after
checking the token, and this module reads the token back from the websocket request path.
"""

from __future__ import annotations

import contextlib
import io
import logging
import threading
from collections.abc import Callable

import viser

from app.viewer.hub import PlaybackHub
from app.viewer.scene import RobotAssets, ViserClientView

log = logging.getLogger(__name__)

UPSTREAM_PATH_PREFIX = "/p/"
# Key light above and behind the participant's viewpoint, shining toward the world origin.
KEY_LIGHT_POSITION = (3.0, -2.0, 4.0)


def client_request_path(server: viser.ViserServer, client: viser.ClientHandle) -> str:
    """The websocket request path a client connected with.

    viser has no public accessor for it; this reads one private attribute, which is why the
    viser version is pinned exactly and a test fails if the attribute moves.
    """
    connection = server._websock_server._live_connections[client.client_id]  # noqa: SLF001
    if connection.request is None:
        raise KeyError(client.client_id)
    return str(connection.request.path)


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


class ViewerServer:
    """Owns the viser server and attaches every connecting client to the participant's hub entry."""

    def __init__(
        self,
        *,
        host: str,
        port: int,
        hub: PlaybackHub,
        assets: RobotAssets,
        on_viewer_event: Callable[[str, str, int], None] | None = None,
    ) -> None:
        self._hub = hub
        self._assets = assets
        self._on_viewer_event = on_viewer_event
        self._views: dict[int, tuple[str, ViserClientView]] = {}
        self._lock = threading.Lock()
        # viser prints its own URL banner; browsers must not use that port, so keep it quiet.
        with contextlib.redirect_stdout(io.StringIO()):
            self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.scene.world_axes.visible = False
        configure_lighting(self.server.scene)
        log.info("internal 3D server on %s:%d (reached only through /viewer)", host, self.port)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    @property
    def port(self) -> int:
        return self.server.get_port()

    def _connect(self, client: viser.ClientHandle) -> None:
        # Runs on viser's thread pool after the client's first camera message.
        try:
            token = token_from_path(client_request_path(self.server, client))
        except KeyError:
            log.warning("viewer client %s vanished before it could be attached", client.client_id)
            return
        snapshot = self._hub.snapshot(token) if token else None
        if token is None or snapshot is None:
            log.warning("viewer client %s has no known participant", client.client_id)
            return
        view = ViserClientView(client, self._assets)
        view_state, pose = snapshot
        view.build(view_state.layout, pose)
        with self._lock:
            self._views[client.client_id] = (token, view)
        self._hub.attach(token, view)
        if self._on_viewer_event:
            self._on_viewer_event(token, "viewer_attached", client.client_id)

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            entry = self._views.pop(client.client_id, None)
        if entry is None:
            return
        token, view = entry
        self._hub.detach(view)
        if self._on_viewer_event:
            self._on_viewer_event(token, "viewer_detached", client.client_id)

    def stop(self) -> None:
        self.server.stop()
