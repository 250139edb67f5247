"""The dashboard's 3D preview of a study motion and replay of what a participant saw.

Both pages embed `/viewer/admin/{preview_id}` (viser's client and its websocket, which the
viewer CSP covers), signed-in experimenters only. Their sections play in the hub unrecorded,
under preview ids that never reach the database: nothing is stored and nobody is created.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated
from urllib.parse import urlparse

from fastapi import APIRouter, Form, HTTPException, Request, Response, WebSocket, status
from fastapi.responses import JSONResponse, RedirectResponse
from starlette.requests import HTTPConnection

from app.api.deps import (
    AdminPageDep,
    DatabaseDep,
    PageCsrfDep,
    PreviewsDep,
    RuntimeDep,
    ViewerDep,
    signed_in,
)
from app.api.templating import render
from app.api.viewer_views import add_view_routes
from app.experimenter.preview import (
    XI_VARIANT_WORDS,
    PreviewNotFound,
    build_preview,
    labels_of,
    load_replay,
    motion_choices,
    preview_playback,
    replay_playback,
)
from app.services import StudyServices
from app.viewer.client_page import camera_query
from app.viewer.hub import is_preview_token

router = APIRouter(prefix="/admin", include_in_schema=False)
viewer_router = APIRouter(prefix="/viewer/admin", include_in_schema=False)


@router.get("/preview")
def preview_page(
    request: Request,
    session: AdminPageDep,
    runtime: RuntimeDep,
    previews: PreviewsDep,
    viewer: ViewerDep,
    block: str | None = None,
    target: int | None = None,
    planner: str | None = None,
) -> Response:
    """Choose a motion of the study; see it in 3D with its path, sections and scores."""
    choices = motion_choices(runtime)
    chosen = preview = entry = None
    problem = None
    if block is not None and target is not None and planner is not None:
        try:
            preview = build_preview(runtime, block, target, planner)
        except PreviewNotFound as exc:
            problem = str(exc)
        else:
            chosen = (block, target, planner)
            initial, sections = preview_playback(preview)
            entry = previews.open(
                owner=session.session_id,
                key=("preview", *chosen),
                initial=initial,
                sections=sections,
            )
    return render(
        request,
        "preview.html",
        session=session,
        nav="preview",
        choices=choices,
        chosen=chosen,
        preview=preview,
        preview_id=entry.preview_id if entry else None,
        viewer_on=viewer is not None,
        camera_query=camera_query(preview.camera) if preview else "",
        labels_of=labels_of,
        xi_words=XI_VARIANT_WORDS,
        problem=problem,
        status_code=status.HTTP_404_NOT_FOUND if problem else status.HTTP_200_OK,
    )


@router.get("/participants/{token}/replay/{trial}")
def replay_page(
    request: Request,
    session: AdminPageDep,
    runtime: RuntimeDep,
    db: DatabaseDep,
    previews: PreviewsDep,
    viewer: ViewerDep,
    token: str,
    trial: int,
) -> Response:
    """What this participant saw on this trial, section by section, with their rankings."""
    try:
        with db.read() as read:
            replay = load_replay(read, runtime, token, trial)
    except PreviewNotFound as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, str(exc)) from None
    initial, sections = replay_playback(replay)
    entry = previews.open(
        owner=session.session_id,
        key=("replay", token, trial),
        initial=initial,
        sections=sections,
    )
    return render(
        request,
        "replay.html",
        session=session,
        nav="participants",
        replay=replay,
        preview=replay.preview,
        preview_id=entry.preview_id,
        viewer_on=viewer is not None,
        camera_query=camera_query(initial.camera) if initial.camera else "",
        labels_of=labels_of,
    )


@router.post("/preview/{preview_id}/play", dependencies=[PageCsrfDep], response_model=None)
def play_section(
    request: Request,
    _session: AdminPageDep,
    previews: PreviewsDep,
    preview_id: str,
    section: Annotated[int, Form()],
    back: Annotated[str, Form(max_length=2000)] = "/admin/preview",
) -> Response:
    """Play one section of an open preview (nothing is stored). Scripts asking for JSON get
    202 {"playing": section}; a plain form goes back to its page."""
    if not is_preview_token(preview_id) or not previews.play(preview_id, section):
        raise HTTPException(
            status.HTTP_404_NOT_FOUND,
            "this preview was closed after a while without use; reload the page",
        )
    if "application/json" in request.headers.get("accept", ""):
        return JSONResponse({"playing": section}, status_code=status.HTTP_202_ACCEPTED)
    return RedirectResponse(_safe_back(back), status_code=status.HTTP_303_SEE_OTHER)


def _safe_back(back: str) -> str:
    """Only a dashboard path of this server is followed."""
    if back.startswith("/admin") and not back.startswith("//"):
        return back
    return "/admin/preview"


# -- the 3D frame ----------------------------------------------------------------------------


def _same_origin(headers: Mapping[str, str], public_url: str | None) -> bool:
    """A browser's websocket says where its page came from: it must be this server (as the
    Host header or the public URL names it). The SameSite=Strict cookie is the main check."""
    origin = headers.get("origin")
    if origin is None:
        return True  # not a browser (scripts, tests): the session cookie is the check
    netloc = urlparse(origin).netloc
    return netloc == headers.get("host") or (
        public_url is not None and netloc == urlparse(public_url).netloc
    )


async def _signed_in_here(connection: HTTPConnection, services: StudyServices) -> bool:
    """A signed-in experimenter; a websocket also from a page of this server."""
    if await signed_in(connection, services.signer, services.db) is None:
        return False
    return not isinstance(connection, WebSocket) or _same_origin(
        connection.headers, services.settings.public_url
    )


async def _preview_open(services: StudyServices, preview_id: str) -> bool:
    return is_preview_token(preview_id) and services.previews.get(preview_id) is not None


add_view_routes(
    viewer_router,
    admits=_signed_in_here,
    exists=_preview_open,
    unknown="no such preview (it may have expired)",
    lock_camera=lambda _services: False,  # experimenters look from anywhere
)
