"""Build the FastAPI app: routers, static files, and the lifespan that owns the services."""

from __future__ import annotations

import asyncio
import gc
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

import anyio.to_thread
from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles

from app.api.errors import add_error_handlers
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
from app.core.config import Settings, get_settings
from app.core.security import BodyLimitMiddleware, SecurityHeadersMiddleware
from app.services import build_services, close_services
from app.study.definition import StudyDefinition
from app.study.definition_loader import load_definition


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
        services = build_services(settings, definition, loop=asyncio.get_running_loop())
        app.state.services = services  # the routes reach it through app/api/deps.py only
        if freeze_heap:
            # What is built by now (motions, meshes, the viewer server, libraries) lives as long
            # as the server: out of the garbage collector's full passes, which walked its 400k
            # objects and stopped every thread, the player's too, for 0.3 s each.
            gc.collect()
            gc.freeze()
        try:
            yield
        finally:
            close_services(services)

    app = FastAPI(
        title="Legible motion study",
        version="0.1.0",
        description="Participant flow, 3D viewer relay and experimenter API of a legibility study.",
        lifespan=lifespan,
        docs_url=None,  # served by routes/docs.py from installed files, not a CDN
        redoc_url=None,
    )
    add_error_handlers(app)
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
