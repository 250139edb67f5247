"""The study server's services, built once per process and closed once (the composition root).

`build_services` makes every long-lived object the routes use (database, motions, player, 3D
server, rate limits, sign-ins, caches, the power job) and starts the player; `close_services`
stops them in reverse. Neither needs FastAPI: tests and benchmarks build them alone.
"""

from __future__ import annotations

import asyncio
import logging
import secrets
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from app import crud
from app.core.auth import SessionSigner, SessionStore
from app.core.config import Settings
from app.core.db import Database
from app.core.ratelimit import RateLimiter
from app.experimenter.analysis_cache import AnalysisCache
from app.experimenter.exposure import exposure_warnings
from app.experimenter.power.jobs import PowerJobs
from app.experimenter.sign_ins import DatabaseSessions
from app.study.definition import StudyDefinition
from app.study.enrolment import new_link_key
from app.study.heartbeat import Heartbeats
from app.study.playback import PlaybackRecorder, recover_interrupted_plays, view_of_token
from app.study.runtime import StudyRuntime, build_runtime
from app.study.viewer_events import ViewerEventLog
from app.viewer.client_bundle import viser_client
from app.viewer.hub import PlaybackHub
from app.viewer.picks import PickBoard
from app.viewer.previews import PreviewRegistry
from app.viewer.scene import CameraSpec, prepare_labels, prepare_tiles, robot_assets
from app.viewer.server import ViewerServer

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class StudyServices:
    """Everything the routes share, one of each per process."""

    settings: Settings
    db: Database
    link_key: str  # signs pilot and simulated links; made once, kept in the database
    runtime: StudyRuntime
    hub: PlaybackHub
    viewer: ViewerServer | None  # None when the 3D server is disabled
    picks: PickBoard
    viewer_log: ViewerEventLog
    previews: PreviewRegistry
    heartbeats: Heartbeats
    enrol_limiter: RateLimiter | None  # None: enrolment is not rate limited
    login_limiter: RateLimiter
    signer: SessionSigner
    analysis_cache: AnalysisCache
    power_jobs: PowerJobs


def camera_spec(definition: StudyDefinition, block: str | None = None) -> CameraSpec:
    """The study's camera for the 3D server: the block's own viewpoint, or the study's when
    `block` is None; the participant may move it if the study allows."""
    viewer = definition.viewer
    camera = viewer.camera if block is None else definition.camera_of(block)
    return CameraSpec(camera, allow_control=viewer.allow_camera_control)


def build_services(
    settings: Settings,
    definition: StudyDefinition,
    *,
    loop: asyncio.AbstractEventLoop | None = None,
) -> StudyServices:
    """Every service of the study server, the player started. The database must be migrated.

    `loop`: the event loop that serves requests (SQLite's transactions run on it); without one
    every transaction runs on the caller's thread.
    """
    db = Database(
        settings.database_url,
        pool_size=settings.worker_threads,  # a connection for each request thread
        sqlite_synchronous=settings.sqlite_synchronous,
    )
    if loop is not None:
        db.bind(loop)
    runtime = build_runtime(definition, rate_hz=settings.playback_hz, cache_dir=settings.cache_dir)
    with db.write() as session:  # made once, shared by every process through the database
        link_key = crud.ensure_link_key(session, new_key=new_link_key())
    for gap in exposure_warnings(runtime):  # the Study page shows the same, with the table
        log.warning("unequal exposure: %s", gap)
    interrupted = recover_interrupted_plays(db, process=settings.process)
    if interrupted:
        log.warning("%d section(s) were cut off by a restart and can be replayed", interrupted)
    picks = PickBoard()
    hubs: list[PlaybackHub] = []  # the event log names objects as the hub shows them

    def label_of(token: str, object_id: int) -> str | None:
        snapshot = hubs[0].snapshot(token) if hubs else None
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
    hubs.append(hub)
    viewer = _viewer_server(settings, runtime, hub, viewer_log) if settings.viewer_enabled else None
    hub.start()
    return StudyServices(
        settings=settings,
        db=db,
        link_key=link_key,
        runtime=runtime,
        hub=hub,
        viewer=viewer,
        picks=picks,
        viewer_log=viewer_log,
        previews=PreviewRegistry(hub),
        heartbeats=Heartbeats(),
        enrol_limiter=(
            RateLimiter(settings.enrol_rate_per_minute) if settings.enrol_rate_per_minute else None
        ),
        login_limiter=RateLimiter(settings.login_attempts_per_minute),
        signer=session_signer(settings, DatabaseSessions(db)),
        analysis_cache=AnalysisCache(),
        power_jobs=_power_jobs(settings, definition),
    )


def close_services(services: StudyServices) -> None:
    """Stop what `build_services` started: the power job, the player, the 3D server, the pool."""
    services.power_jobs.stop()
    services.hub.stop()
    if services.viewer is not None:
        services.viewer.stop()
    services.db.dispose()


def _viewer_server(
    settings: Settings, runtime: StudyRuntime, hub: PlaybackHub, viewer_log: ViewerEventLog
) -> ViewerServer:
    """The internal 3D server, with its meshes, tiles and labels made ahead of the first view."""
    definition = runtime.definition
    assets = robot_assets(settings.mesh_ratio, str(settings.cache_dir))
    prepare_tiles(runtime.layouts.values(), definition.ranking_size)
    prepare_labels(
        (runtime.layouts[block.name], definition.camera_of(block.name))
        for block in definition.blocks
    )
    viser_client()  # unpacked now (0.1 s), not while the first viewer page waits
    return ViewerServer(
        host=settings.viser_host,
        port=settings.viser_port,
        hub=hub,
        assets=assets,
        on_viewer_event=viewer_log.viewer,
        camera=camera_spec(definition),
        on_pick=viewer_log.pick,
        on_camera=viewer_log.camera,
    )


def _power_jobs(settings: Settings, definition: StudyDefinition) -> PowerJobs:
    """The Pilot page's power simulation, run as a process of its own."""
    return PowerJobs(
        # Per process: several processes may share the cache (and would share the progress).
        work_dir=Path(settings.cache_dir) / "pilot" / settings.process,
        environment={  # the power process reads the same study, motions and database
            "STUDY_DATABASE_URL": settings.database_url,
            "STUDY_DEFINITION": str(definition.source),
            "STUDY_CACHE_DIR": str(settings.cache_dir),
            "STUDY_PLAYBACK_HZ": str(settings.playback_hz),
        },
    )


def session_signer(settings: Settings, store: SessionStore) -> SessionSigner:
    """The dashboard's cookie signer: STUDY_SECRET_KEY, else a random key for this process."""
    key = settings.secret_key.get_secret_value() if settings.secret_key else None
    return SessionSigner(
        key or secrets.token_urlsafe(32),
        max_age_s=int(settings.admin_session_hours * 3600),
        store=store,
    )
