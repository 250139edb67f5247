"""The 3D view's page and websocket, made once for each kind of view (a participant's view,
an experimenter's preview): viser's client page, and a relay to the internal viser server on
the same path. Each kind says who may open it and which of its views exist."""

from __future__ import annotations

from collections.abc import Awaitable, Callable

from fastapi import APIRouter, HTTPException, Request, Response, WebSocket, status
from starlette.requests import HTTPConnection

from app.api.deps import ServicesDep
from app.services import StudyServices
from app.viewer.client_page import viewer_html
from app.viewer.relay import CLOSE_UNKNOWN_TOKEN, relay

CLOSE_NOT_SIGNED_IN = 4401
VIEWER_PAGE_HEADERS = {"Cache-Control": "no-store", "X-Robots-Tag": "noindex"}

# Whether this request or websocket may open views of this kind at all (e.g. signed in).
Admits = Callable[[HTTPConnection, StudyServices], Awaitable[bool]]
# Whether the view of this id exists now.
Exists = Callable[[StudyServices, str], Awaitable[bool]]


def add_view_routes(
    router: APIRouter,
    *,
    exists: Exists,
    unknown: str,
    lock_camera: Callable[[StudyServices], bool],
    admits: Admits | None = None,
) -> None:
    """`GET /{view_id}` (the page) and `WS /{view_id}` (its relay) on `router`.

    Refused in this order: not admitted (401; the websocket closes with CLOSE_NOT_SIGNED_IN),
    the 3D server disabled (503), no such view (404 with `unknown`; CLOSE_UNKNOWN_TOKEN).
    """

    @router.get("/{view_id}")
    async def viewer_page(request: Request, view_id: str, services: ServicesDep) -> Response:
        """viser's single-file client; it connects back to this same path by websocket."""
        if admits is not None and not await admits(request, services):
            raise HTTPException(status.HTTP_401_UNAUTHORIZED, "admin sign-in required")
        if services.viewer is None:
            raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, "the 3D server is disabled")
        if not await exists(services, view_id):
            raise HTTPException(status.HTTP_404_NOT_FOUND, unknown)
        asset = services.viewer.assets.mesh_asset
        page = viewer_html(
            lock_camera=lock_camera(services),
            preload=asset.url if asset is not None else None,
            antialias=services.runtime.definition.viewer.antialias,  # every view drawn alike
        )
        return Response(page, media_type="text/html; charset=utf-8", headers=VIEWER_PAGE_HEADERS)

    @router.websocket("/{view_id}")
    async def viewer_socket(websocket: WebSocket, view_id: str, services: ServicesDep) -> None:
        """Relay to the internal viser server; refused at the handshake like the page."""
        if admits is not None and not await admits(websocket, services):
            await websocket.close(code=CLOSE_NOT_SIGNED_IN)
            return
        viewer = services.viewer
        if viewer is None or not await exists(services, view_id):
            await websocket.close(code=CLOSE_UNKNOWN_TOKEN)
            return
        upstream = f"ws://{services.settings.viser_host}:{viewer.port}/p/{view_id}"
        await relay(websocket, upstream, streams=viewer.streams)
