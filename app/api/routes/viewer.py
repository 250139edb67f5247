"""The participant's 3D view: viser's client page and its websocket, both tied to the token."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request, Response, WebSocket, status

from app import crud
from app.viewer import assets
from app.viewer.client_bundle import viser_client
from app.viewer.client_page import viewer_html
from app.viewer.hub import is_preview_token
from app.viewer.relay import CLOSE_UNKNOWN_TOKEN, relay

router = APIRouter(prefix="/viewer", tags=["viewer"], include_in_schema=False)


def _known(app_state, token: str) -> bool:  # type: ignore[no-untyped-def]
    if is_preview_token(token):  # experimenters' previews: /viewer/admin/{id}, never here
        return False
    with app_state.db.read() as session:
        return crud.get_participant_row(session, token=token) is not None


@router.get("/assets/{name}")
def viewer_asset(name: str, request: Request) -> Response:
    """What every viewer shares: the robot's mesh data that the GLBs reference, and viser's
    client (its script, styles and zstd decoder)."""
    viewer = request.app.state.viewer
    if viewer is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, "no such asset")
    client = viser_client()
    asset = assets.find(name, (viewer.assets.mesh_asset, *(client.assets if client else ())))
    if asset is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, "no such asset")
    answer = assets.reply(
        asset,
        if_none_match=request.headers.get("if-none-match"),
        accept_encoding=request.headers.get("accept-encoding"),
    )
    return Response(answer.body, status_code=answer.status, headers=answer.headers)


@router.get("/{token}")
def viewer_page(token: str, request: Request) -> Response:
    """viser's single-file client; it connects back to this same path by websocket."""
    if request.app.state.viewer is None:
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, "the 3D server is disabled")
    if not _known(request.app.state, token):
        raise HTTPException(status.HTTP_404_NOT_FOUND, "unknown participant token")
    asset = request.app.state.viewer.assets.mesh_asset
    viewer = request.app.state.runtime.definition.viewer
    return Response(
        viewer_html(
            lock_camera=not viewer.allow_camera_control,
            preload=asset.url if asset is not None else None,
            antialias=viewer.antialias,
        ),
        media_type="text/html; charset=utf-8",
        headers={"Cache-Control": "no-store", "X-Robots-Tag": "noindex"},
    )


@router.websocket("/{token}")
async def viewer_socket(websocket: WebSocket, token: str) -> None:
    """Relay to the internal viser server; unknown tokens are refused at the handshake."""
    state = websocket.app.state
    if state.viewer is None or not await state.db.run(lambda: _known(state, token)):
        await websocket.close(code=CLOSE_UNKNOWN_TOKEN)
        return
    upstream = f"ws://{state.settings.viser_host}:{state.viewer.port}/p/{token}"
    await relay(websocket, upstream, streams=state.viewer.streams)
