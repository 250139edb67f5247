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

from app.api.deps import AdminPageDep, DatabaseDep, PageCsrfDep, RuntimeDep, signed_in
from app.api.templating import render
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
from app.viewer.hub import is_preview_token
from app.viewer.previews import PreviewRegistry
from app.viewer.relay import CLOSE_UNKNOWN_TOKEN, camera_query, relay, viewer_html

router = APIRouter(prefix="/admin", include_in_schema=False)
viewer_router = APIRouter(prefix="/viewer/admin", include_in_schema=False)

CLOSE_NOT_SIGNED_IN = 4401


def _previews(request: Request) -> PreviewRegistry:
    return request.app.state.previews


def _viewer_on(request: Request) -> bool:
    return request.app.state.viewer is not None


@router.get("/preview")
def preview_page(
    request: Request,
    session: AdminPageDep,
    runtime: RuntimeDep,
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
            entry = _previews(request).open(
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
        viewer_on=_viewer_on(request),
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
    entry = _previews(request).open(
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
        viewer_on=_viewer_on(request),
        camera_query=camera_query(initial.camera) if initial.camera else "",
        labels_of=labels_of,
    )


@router.post("/preview/{preview_id}/play", dependencies=[PageCsrfDep], response_model=None)
def play_section(
    request: Request,
    _session: AdminPageDep,
    preview_id: str,
    section: Annotated[int, Form()],
    back: Annotated[str, Form(max_length=2000)] = "/admin/preview",
) -> Response:
    """Play one section of an open preview (nothing is stored). Scripts asking for JSON get
    202 {"playing": section}; a plain form goes back to its page."""
    if not is_preview_token(preview_id) or not _previews(request).play(preview_id, section):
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


@viewer_router.get("/{preview_id}")
async def preview_viewer_page(request: Request, preview_id: str) -> Response:
    """viser's client for an open preview; it connects back to this path by websocket."""
    state = request.app.state
    if await signed_in(request, state.signer, state.db) is None:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "admin sign-in required")
    if not _viewer_on(request):
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, "the 3D server is disabled")
    if not is_preview_token(preview_id) or _previews(request).get(preview_id) is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, "no such preview (it may have expired)")
    asset = request.app.state.viewer.assets.mesh_asset
    return Response(
        viewer_html(
            lock_camera=False,
            preload=asset.url if asset is not None else None,
            # Drawn as the participants' views are drawn.
            antialias=request.app.state.runtime.definition.viewer.antialias,
        ),
        media_type="text/html; charset=utf-8",
        headers={"Cache-Control": "no-store", "X-Robots-Tag": "noindex"},
    )


@viewer_router.websocket("/{preview_id}")
async def preview_viewer_socket(websocket: WebSocket, preview_id: str) -> None:
    """Relay to the internal viser server; refused without a sign-in or an open preview."""
    state = websocket.app.state
    if await signed_in(websocket, state.signer, state.db) is None or not _same_origin(
        websocket.headers, state.settings.public_url
    ):
        await websocket.close(code=CLOSE_NOT_SIGNED_IN)
        return
    if (
        state.viewer is None
        or not is_preview_token(preview_id)
        or state.previews.get(preview_id) is None
    ):
        await websocket.close(code=CLOSE_UNKNOWN_TOKEN)
        return
    upstream = f"ws://{state.settings.viser_host}:{state.viewer.port}/p/{preview_id}"
    await relay(websocket, upstream, streams=state.viewer.streams)
