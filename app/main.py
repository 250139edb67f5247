"""Build the FastAPI app: routers, static files, and the lifespan that owns the 3D server."""

from __future__ import annotations

import asyncio
import gc
import logging
import secrets
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from functools import partial
from pathlib import Path
from typing import Any
from urllib.parse import urlencode

import anyio.to_thread
from fastapi import FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles
from pydantic_core import to_jsonable_python
from starlette.exceptions import HTTPException as StarletteHTTPException

from app import crud
from app.api.deps import SignInRequired, signed_in
from app.api.routes import (
    admin,
    dashboard,
    dashboard_analysis,
    dashboard_auth,
    dashboard_downloads,
    dashboard_pilot,
    dashboard_viewer,
    docs,
    favicon,
    health,
    pages,
    participants,
    viewer,
)
from app.api.routes.pages import STATIC_DIR
from app.api.sign_ins import DatabaseSessions
from app.api.templating import render
from app.core.auth import SessionSigner, SessionStore
from app.core.config import Settings, get_settings
from app.core.db import Database, DatabaseBusy
from app.core.ratelimit import RateLimiter
from app.core.security import BodyLimitMiddleware, SecurityHeadersMiddleware
from app.experimenter.analysis_cache import AnalysisCache
from app.experimenter.exposure import exposure_warnings
from app.experimenter.pilot import PowerJobs
from app.study.definition import StudyDefinition
from app.study.definition_loader import load_definition
from app.study.enrolment import new_link_key
from app.study.errors import (
    AlreadyStarted,
    EnrolmentRefused,
    InvalidAnswer,
    ResumeLinkInvalid,
    StepConflict,
    SubmissionConflict,
)
from app.study.heartbeat import Heartbeats
from app.study.playback import PlaybackRecorder, recover_interrupted_plays, view_of_token
from app.study.runtime import build_runtime
from app.study.viewer_events import ViewerEventLog
from app.viewer.hub import PlaybackHub
from app.viewer.picks import PickBoard
from app.viewer.previews import PreviewRegistry

log = logging.getLogger(__name__)

BUSY_RETRY_AFTER_S = 1
DASHBOARD_PREFIX = "/admin/"
# The study's refusals, whose messages are written for the participant, and their statuses.
REFUSALS: dict[type[Exception], int] = {
    StepConflict: 409,
    AlreadyStarted: 409,
    ResumeLinkInvalid: 404,
    InvalidAnswer: 422,
    EnrolmentRefused: 403,
}


def create_app(
    settings: Settings | None = None,
    definition: StudyDefinition | None = None,
    *,
    freeze_heap: bool = False,
) -> FastAPI:
    """The study server. The database must already be migrated (`python -m app serve` does).

    `freeze_heap` (the served process; not tests, which start many apps in one process): once
    started, keep what was built out of the garbage collector's full passes (`gc.freeze`).
    """
    settings = settings or get_settings()
    definition = definition or load_definition(settings.definition)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # Requests run on this many threads, and the pool has a connection for each of them.
        anyio.to_thread.current_default_thread_limiter().total_tokens = settings.worker_threads
        db = Database(
            settings.database_url,
            pool_size=settings.worker_threads,
            sqlite_synchronous=settings.sqlite_synchronous,
        )
        db.bind(asyncio.get_running_loop())
        runtime = build_runtime(
            definition, rate_hz=settings.playback_hz, cache_dir=settings.cache_dir
        )
        with db.write() as session:  # made once, shared by every process through the database
            link_key = crud.ensure_link_key(session, new_key=new_link_key())
        for gap in exposure_warnings(runtime):  # the Study page shows the same, with the table
            log.warning("unequal exposure: %s", gap)
        interrupted = recover_interrupted_plays(db, process=settings.process)
        if interrupted:
            log.warning("%d section(s) were cut off by a restart and can be replayed", interrupted)
        picks = PickBoard()
        hub: PlaybackHub | None = None

        def label_of(token: str, object_id: int) -> str | None:
            snapshot = hub.snapshot(token) if hub is not None else None
            objects = snapshot[0].layout.objects if snapshot is not None else ()
            return next((o.label for o in objects if o.id == object_id), None)

        viewer_log = ViewerEventLog(db=db, picks=picks, label_of=label_of)
        hub = PlaybackHub(
            rate_hz=settings.playback_hz,
            speed=settings.playback_speed,
            require_viewer=settings.require_viewer and settings.viewer_enabled,
            listener=PlaybackRecorder(db=db, runtime=runtime, process=settings.process),
            view_provider=partial(view_of_token, db, runtime),
        )
        viewer_server = None
        if settings.viewer_enabled:
            from app.viewer.client_bundle import viser_client
            from app.viewer.scene import CameraSpec, prepare_labels, prepare_tiles, robot_assets
            from app.viewer.server import ViewerServer

            viewer = definition.viewer
            assets = robot_assets(settings.mesh_ratio, str(settings.cache_dir))
            prepare_tiles(runtime.layouts.values(), definition.ranking_size)
            prepare_labels(
                (runtime.layouts[block.name], definition.camera_of(block.name))
                for block in definition.blocks
            )
            viser_client()  # unpacked now (0.1 s), not while the first viewer page waits
            viewer_server = ViewerServer(
                host=settings.viser_host,
                port=settings.viser_port,
                hub=hub,
                assets=assets,
                on_viewer_event=viewer_log.viewer,
                camera=CameraSpec(viewer.camera, allow_control=viewer.allow_camera_control),
                on_pick=viewer_log.pick,
                on_camera=viewer_log.camera,
            )
        hub.start()
        app.state.settings = settings
        app.state.db = db
        app.state.link_key = link_key
        app.state.runtime = runtime
        app.state.hub = hub
        app.state.viewer = viewer_server
        app.state.picks = picks
        app.state.viewer_log = viewer_log
        app.state.previews = PreviewRegistry(hub)
        app.state.enrol_limiter = (
            RateLimiter(settings.enrol_rate_per_minute) if settings.enrol_rate_per_minute else None
        )
        app.state.heartbeats = Heartbeats()
        app.state.analysis_cache = AnalysisCache()
        app.state.power_jobs = PowerJobs(
            # Per process: several processes may share the cache (and would share the progress).
            work_dir=Path(settings.cache_dir) / "pilot" / settings.process,
            environment={  # the power process reads the same study, motions and database
                "STUDY_DATABASE_URL": settings.database_url,
                "STUDY_DEFINITION": str(definition.source),
                "STUDY_CACHE_DIR": str(settings.cache_dir),
                "STUDY_PLAYBACK_HZ": str(settings.playback_hz),
            },
        )
        app.state.signer = session_signer(settings, DatabaseSessions(db))
        app.state.login_limiter = RateLimiter(settings.login_attempts_per_minute)
        if freeze_heap:
            # What is built by now (motions, meshes, the viewer server, libraries) lives as long
            # as the server: out of the garbage collector's full passes, which walked its 400k
            # objects and stopped every thread, the player's too, for 0.3 s each.
            gc.collect()
            gc.freeze()
        try:
            yield
        finally:
            app.state.power_jobs.stop()
            hub.stop()
            if viewer_server is not None:
                viewer_server.stop()
            db.dispose()

    app = FastAPI(
        title="Legible motion study",
        version="0.1.0",
        description="Participant flow, 3D viewer relay and experimenter API of a legibility study.",
        lifespan=lifespan,
        docs_url=None,  # served by routes/docs.py from installed files, not a CDN
        redoc_url=None,
    )
    _add_error_handlers(app)
    app.add_middleware(BodyLimitMiddleware, max_body_bytes=settings.max_body_bytes)
    # Outermost: on every response, 413s too.
    app.add_middleware(
        SecurityHeadersMiddleware,
        process_name=settings.process_name,  # set only where several processes serve a study
        https=settings.secure_cookies,
    )
    app.include_router(participants.router)
    app.include_router(admin.router)
    app.include_router(dashboard_auth.router)
    app.include_router(dashboard.router)
    app.include_router(dashboard_downloads.router)
    app.include_router(dashboard_analysis.router)
    app.include_router(dashboard_pilot.router)
    app.include_router(dashboard_viewer.router)
    app.include_router(dashboard_viewer.viewer_router)
    app.include_router(viewer.router)
    app.include_router(health.router)
    app.include_router(favicon.router)
    app.include_router(pages.router)
    app.include_router(docs.router)
    app.mount(docs.DOCS_ASSETS_PATH, docs.docs_assets(), name="docs-assets")
    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")
    return app


def session_signer(settings: Settings, store: SessionStore) -> SessionSigner:
    """The dashboard's cookie signer: STUDY_SECRET_KEY, else a random key for this process."""
    key = settings.secret_key.get_secret_value() if settings.secret_key else None
    return SessionSigner(
        key or secrets.token_urlsafe(32),
        max_age_s=int(settings.admin_session_hours * 3600),
        store=store,
    )


# Where a problem is: the request's parts, then the API's own field names. Any other name in a
# location is one the client sent (a link parameter, an unknown field) and is not repeated back.
REQUEST_PARTS = frozenset({"body", "query", "path", "header", "cookie"})
SENT_NAME = "(a name in the request)"


def schema_names(app: FastAPI) -> frozenset[str]:
    """Every field and parameter name of the API's OpenAPI schema."""
    schema = app.openapi()
    names = set(REQUEST_PARTS)
    for component in schema.get("components", {}).get("schemas", {}).values():
        names.update(component.get("properties", {}))
    for operations in schema.get("paths", {}).values():
        for operation in operations.values():
            names.update(p["name"] for p in operation.get("parameters", []) if "name" in p)
    return frozenset(names)


def _problems(exc: RequestValidationError, known: frozenset[str]) -> list[dict[str, Any]]:
    """Pydantic's errors without the input (and its context), which may be megabytes long, and
    without any name the client chose."""
    return [
        {
            "loc": [
                part if isinstance(part, int) else str(part) if str(part) in known else SENT_NAME
                for part in error["loc"]
            ],
            "msg": str(error["msg"])[:300],
            "type": str(error["type"]),
        }
        for error in exc.errors()[:20]
    ]


def _add_error_handlers(app: FastAPI) -> None:
    """Every error is JSON {"detail": ...} with a readable message and nothing echoed back."""

    known: list[frozenset[str]] = []  # the schema's names, read at the first malformed request

    @app.exception_handler(RequestValidationError)
    async def _malformed(_request: Request, exc: RequestValidationError) -> JSONResponse:
        if not known:
            known.append(schema_names(app))
        return JSONResponse({"detail": _problems(exc, known[0])}, status_code=422)

    async def _refused(_request: Request, exc: Exception) -> JSONResponse:
        code = next(code for kind, code in REFUSALS.items() if isinstance(exc, kind))
        body: dict[str, Any] = {"detail": str(exc)}
        if isinstance(exc, SubmissionConflict):  # what the server kept for that step
            body["stored"] = to_jsonable_python(exc.stored)  # as the 200 body gives it
        return JSONResponse(body, status_code=code)

    for refusal in REFUSALS:
        app.add_exception_handler(refusal, _refused)

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException) -> Response:
        # The dashboard's forms and links get a page that says what went wrong; the API JSON.
        path = request.url.path
        if path.startswith(DASHBOARD_PREFIX) and request.method in ("GET", "POST"):
            back = "/admin" if request.method == "GET" else path.rsplit("/", 1)[0] or "/admin"
            session = await signed_in(request, request.app.state.signer, request.app.state.db)
            return render(
                request,
                "problem.html",
                session=session,
                heading="That did not work",
                message=str(exc.detail),
                back=request.headers.get("referer") or back,
                status_code=exc.status_code,
            )
        return await http_exception_handler(request, exc)

    @app.exception_handler(SignInRequired)
    async def _sign_in(_request: Request, exc: SignInRequired) -> RedirectResponse:
        return RedirectResponse(
            f"/admin/login?{urlencode({'next': exc.next_path})}",
            status_code=303,
            headers={"Cache-Control": "no-store"},
        )

    @app.exception_handler(DatabaseBusy)
    async def _busy(_request: Request, exc: DatabaseBusy) -> JSONResponse:
        log.warning("database busy, request refused for a retry: %s", exc)
        return JSONResponse(
            {"detail": "the study is busy right now; nothing was stored, please try again"},
            status_code=503,
            headers={"Retry-After": str(BUSY_RETRY_AFTER_S)},
        )
