"""The participant's 3D view: viser's client page and its websocket, both tied to the token."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request, Response, WebSocket, status

from app import crud
from app.viewer.hub import is_preview_token
from app.viewer.relay import CLOSE_UNKNOWN_TOKEN, relay, viewer_html

router = APIRouter(prefix="/viewer", tags=["viewer"], include_in_schema=False)


def _known(app_state, token: str) -> bool:  # type: ignore[no-untyped-def]
    if is_preview_token(token):  # experimenters' previews: /viewer/admin/{id}, never here
        return False
    with app_state.db.read() as session:
        return crud.get_participant_row(session, token=token) is not None


@router.get("/{token}")
def viewer_page(token: str, request: Request) -> Response:
    """viser's single-file client; it connects back to this same path by websocket."""
    if request.app.state.viewer is None:
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, "the 3D server is disabled")
    if not _known(request.app.state, token):
        raise HTTPException(status.HTTP_404_NOT_FOUND, "unknown participant token")
    return Response(
        viewer_html(
            lock_camera=not request.app.state.runtime.definition.viewer.allow_camera_control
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
    await relay(websocket, f"ws://{state.settings.viser_host}:{state.viewer.port}/p/{token}")
