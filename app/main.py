"""Build the FastAPI app: routers, static files, and the lifespan that owns the 3D server."""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles

from app import crud
from app.api.routes import admin, pages, participants, viewer
from app.api.routes.pages import STATIC_DIR
from app.core.config import Settings, get_settings
from app.core.db import make_engine, make_session_factory, session_scope
from app.study import service
from app.study.definition import StudyDefinition, load_definition
from app.study.runtime import build_runtime
from app.viewer.hub import PlaybackHub, ViewState
from app.viewer.picks import PickBoard

log = logging.getLogger(__name__)


def create_app(
    settings: Settings | None = None, definition: StudyDefinition | None = None
) -> FastAPI:
    """The study server. The database must already be migrated (`python -m app serve` does)."""
    settings = settings or get_settings()
    definition = definition or load_definition(settings.definition)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        engine = make_engine(settings.database_url)
        factory = make_session_factory(engine)
        runtime = build_runtime(
            definition, rate_hz=settings.playback_hz, cache_dir=settings.cache_dir
        )
        interrupted = service.recover_interrupted_plays(factory)
        if interrupted:
            log.warning("%d section(s) were cut off by a restart and can be replayed", interrupted)

        def view_provider(token: str) -> ViewState | None:
            with session_scope(factory) as session:
                participant = crud.get_participant(session, token=token)
                return service.view_for(runtime, participant) if participant else None

        def log_event(token: str, kind: str, detail: dict) -> None:
            with session_scope(factory) as session:
                participant = crud.get_participant(session, token=token)
                if participant is not None:
                    crud.add_event(session, participant_id=participant.id, kind=kind, detail=detail)

        def on_viewer_event(token: str, kind: str, client_id: int) -> None:
            log_event(token, kind, {"client": client_id})

        picks = PickBoard()

        def on_pick(token: str, object_id: int) -> None:
            seq = picks.add(token, object_id)
            log_event(token, "object_clicked", {"object": object_id, "seq": seq})

        def on_camera(token: str, client_id: int, position: tuple, look_at: tuple) -> None:
            log_event(
                token,
                "camera_changed",
                {"client": client_id, "position": list(position), "look_at": list(look_at)},
            )

        recorder = service.PlaybackRecorder(factory=factory, runtime=runtime)
        hub = PlaybackHub(
            rate_hz=settings.playback_hz,
            speed=settings.playback_speed,
            require_viewer=settings.require_viewer and settings.viewer_enabled,
            listener=recorder,
            view_provider=view_provider,
        )
        recorder.hub = hub
        viewer_server = None
        if settings.viewer_enabled:
            from app.viewer.scene import CameraSpec, robot_assets
            from app.viewer.server import ViewerServer

            viewer = definition.viewer
            assets = robot_assets(settings.mesh_ratio, str(settings.cache_dir))
            viewer_server = ViewerServer(
                host=settings.viser_host,
                port=settings.viser_port,
                hub=hub,
                assets=assets,
                on_viewer_event=on_viewer_event,
                camera=CameraSpec(
                    position=viewer.camera_position,
                    look_at=viewer.camera_look_at,
                    allow_control=viewer.allow_camera_control,
                ),
                on_pick=on_pick,
                on_camera=on_camera,
            )
        hub.start()
        app.state.settings = settings
        app.state.engine = engine
        app.state.session_factory = factory
        app.state.runtime = runtime
        app.state.hub = hub
        app.state.viewer = viewer_server
        app.state.picks = picks
        try:
            yield
        finally:
            hub.stop()
            if viewer_server is not None:
                viewer_server.stop()
            engine.dispose()

    app = FastAPI(
        title="Legible motion study",
        version="0.1.0",
        description="Participant flow, 3D viewer relay and experimenter API of a legibility study.",
        lifespan=lifespan,
    )

    @app.exception_handler(service.StepConflict)
    async def _conflict(_request: Request, exc: service.StepConflict) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=409)

    @app.exception_handler(service.InvalidAnswer)
    async def _invalid(_request: Request, exc: service.InvalidAnswer) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=422)

    app.include_router(participants.router)
    app.include_router(admin.router)
    app.include_router(viewer.router)
    app.include_router(pages.router)
    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")
    return app
