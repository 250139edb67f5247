"""The participant's 3D view: viser's client page and its websocket, both tied to the token."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request, Response, status

from app import crud
from app.api.deps import UNKNOWN_TOKEN, ViewerDep
from app.api.viewer_views import add_view_routes
from app.services import StudyServices
from app.viewer import assets
from app.viewer.client_bundle import viser_client
from app.viewer.hub import is_preview_token

router = APIRouter(prefix="/viewer", tags=["viewer"], include_in_schema=False)


@router.get("/assets/{name}")
async def viewer_asset(name: str, request: Request, viewer: ViewerDep) -> Response:
    """What every viewer shares: the robot's mesh data that the GLBs reference, and viser's
    client (its script, styles and zstd decoder)."""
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


async def _enrolled(services: StudyServices, token: str) -> bool:
    """Whether the token is a participant's (experimenters' previews are /viewer/admin/{id})."""
    if is_preview_token(token):
        return False

    def read() -> bool:
        with services.db.read() as session:
            return crud.get_participant_row(session, token=token) is not None

    return await services.db.run(read)


def _camera_locked(services: StudyServices) -> bool:
    return not services.runtime.definition.viewer.allow_camera_control


# Declared after /assets/{name}, which it would otherwise shadow.
add_view_routes(router, exists=_enrolled, unknown=UNKNOWN_TOKEN, lock_camera=_camera_locked)
