"""Dependency aliases shared by the routes, and the plumbing every route uses the same way."""

from __future__ import annotations

import logging
import math
import secrets
from collections.abc import Callable
from typing import Annotated, TypeVar

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPBasic, HTTPBasicCredentials
from sqlalchemy import Row
from sqlalchemy.orm import Session
from starlette.requests import HTTPConnection

from app import crud
from app.core.auth import (
    COOKIE_NAME,
    CSRF_FIELD,
    CSRF_HEADER,
    AdminSession,
    SessionSigner,
    csrf_matches,
    password_matches,
)
from app.core.config import Settings
from app.core.db import Database
from app.experimenter import overview
from app.experimenter.analysis_cache import AnalysisCache
from app.experimenter.overview import Overview
from app.experimenter.power.jobs import PowerJobs
from app.models import utcnow
from app.services import StudyServices
from app.study.heartbeat import Heartbeats
from app.study.runtime import StudyRuntime
from app.viewer.hub import PlaybackHub
from app.viewer.picks import PickBoard
from app.viewer.previews import PreviewRegistry
from app.viewer.server import ViewerServer

log = logging.getLogger(__name__)

ADMIN_USER = "admin"
UNKNOWN_TOKEN = "unknown participant token"
T = TypeVar("T")


def services_of(connection: HTTPConnection) -> StudyServices:
    """The app's services (app/services.py): the one object app/main.py keeps on app.state."""
    services: StudyServices = connection.app.state.services
    return services


def running_services(connection: HTTPConnection) -> StudyServices | None:
    """The app's services, or None before the app has started (or after it stopped)."""
    return getattr(connection.app.state, "services", None)


# Each service as a dependency. `async` so FastAPI resolves them on the event loop: a plain
# `def` dependency costs a hop to the thread pool on every request. Routes are `async` too
# where their work is short and goes through `Database.run`; a plain `def` route (signing in,
# building a 3D preview) does slower work on a worker thread, off the event loop.
async def get_services(connection: HTTPConnection) -> StudyServices:
    return services_of(connection)


async def get_database(connection: HTTPConnection) -> Database:
    return services_of(connection).db


async def get_settings(connection: HTTPConnection) -> Settings:
    return services_of(connection).settings


async def get_runtime(connection: HTTPConnection) -> StudyRuntime:
    return services_of(connection).runtime


async def get_hub(connection: HTTPConnection) -> PlaybackHub:
    return services_of(connection).hub


async def get_picks(connection: HTTPConnection) -> PickBoard:
    return services_of(connection).picks


async def get_heartbeats(connection: HTTPConnection) -> Heartbeats:
    return services_of(connection).heartbeats


async def get_link_key(connection: HTTPConnection) -> str:
    return services_of(connection).link_key


async def get_viewer(connection: HTTPConnection) -> ViewerServer | None:
    return services_of(connection).viewer


async def get_previews(connection: HTTPConnection) -> PreviewRegistry:
    return services_of(connection).previews


async def get_analysis_cache(connection: HTTPConnection) -> AnalysisCache:
    return services_of(connection).analysis_cache


async def get_power_jobs(connection: HTTPConnection) -> PowerJobs:
    return services_of(connection).power_jobs


async def get_signer(connection: HTTPConnection) -> SessionSigner:
    return services_of(connection).signer


ServicesDep = Annotated[StudyServices, Depends(get_services)]
DatabaseDep = Annotated[Database, Depends(get_database)]
LinkKeyDep = Annotated[str, Depends(get_link_key)]  # signs pilot and simulated links
SettingsDep = Annotated[Settings, Depends(get_settings)]
RuntimeDep = Annotated[StudyRuntime, Depends(get_runtime)]
HubDep = Annotated[PlaybackHub, Depends(get_hub)]
PicksDep = Annotated[PickBoard, Depends(get_picks)]
HeartbeatsDep = Annotated[Heartbeats, Depends(get_heartbeats)]
ViewerDep = Annotated[ViewerServer | None, Depends(get_viewer)]  # None: the 3D server is off
PreviewsDep = Annotated[PreviewRegistry, Depends(get_previews)]
AnalysisCacheDep = Annotated[AnalysisCache, Depends(get_analysis_cache)]
PowerJobsDep = Annotated[PowerJobs, Depends(get_power_jobs)]
SignerDep = Annotated[SessionSigner, Depends(get_signer)]


def client_address(request: Request) -> str:
    """The client's address as the rate limits key it (behind a trusted proxy: the proxy's
    X-Forwarded-For, as uvicorn set it); never stored."""
    return request.client.host if request.client else "unknown"


def enrol_wait_s(request: Request) -> float:
    """0 if this client may enrol someone now, else the seconds to wait (rate limit)."""
    limiter = services_of(request).enrol_limiter
    if limiter is None:
        return 0.0
    return limiter.acquire(client_address(request))


def sign_in_wait_s(request: Request) -> float:
    """0 if this client may try a password now, else the seconds to wait.

    One limit for every way a password is tried (the sign-in form and HTTP Basic): wrong
    passwords from an address are counted together, and while it waits both refuse it.
    """
    return services_of(request).login_limiter.wait_s(client_address(request))


def sign_in_failed(request: Request) -> None:
    """Count a wrong password of this client."""
    services_of(request).login_limiter.acquire(client_address(request))


def retry_after(wait_s: float) -> int:
    """Whole seconds for a Retry-After header (at least 1)."""
    return max(1, math.ceil(wait_s))


def too_many_enrolments(wait_s: float) -> HTTPException:
    """The 429 for a client that enrolled too many people in a short time."""
    seconds = retry_after(wait_s)
    return HTTPException(
        status.HTTP_429_TOO_MANY_REQUESTS,
        "too many people started the study from this network in a short time; "
        f"please wait {seconds} s and try again",
        headers={"Retry-After": str(seconds)},
    )


async def limit_enrolment(request: Request) -> None:
    """Refuses (429) a client over the enrolment rate limit."""
    wait = enrol_wait_s(request)
    if wait > 0:
        raise too_many_enrolments(wait)


EnrolGuardDep = Annotated[None, Depends(limit_enrolment)]


async def run_write(db: Database, fn: Callable[[Session], T]) -> T:
    """`fn` in one write transaction, run as the database runs requests (see Database.run)."""

    def write() -> T:
        with db.write() as session:
            return fn(session)

    return await db.run(write)


async def run_erasure(db: Database, fn: Callable[[Session], T]) -> T:
    """An erasure (`fn`) in one write transaction, then its rows out of the files too."""
    result = await run_write(db, fn)
    busy = await db.run(db.purge_deleted)
    if busy is not None and busy[0]:
        log.warning("after an erasure the write-ahead log could not be emptied yet (readers)")
    return result


def participant_or_404(session: Session, token: str, *, for_update: bool = False) -> Row:
    """The participant of the token in the path (step columns); 404 for an unknown token.

    `for_update` locks the row (PostgreSQL) for a transaction that writes next.
    """
    participant = crud.get_participant_row(session, token=token, for_update=for_update)
    if participant is None:
        raise unknown_token()
    return participant


def unknown_token() -> HTTPException:
    """The 404 for a participant token that names nobody (the API, the 3D view)."""
    return HTTPException(status.HTTP_404_NOT_FOUND, UNKNOWN_TOKEN)


def overview_now(session: Session, *, runtime: StudyRuntime, settings: Settings) -> Overview:
    """The study's overview now, as the API and the dashboard show it."""
    return overview.study_overview(
        session,
        definition=runtime.definition,
        steps=runtime.steps,
        n_practice=runtime.pages.n_practice,
        n_trials=runtime.pages.n_trials,
        now=utcnow(),
        online_s=settings.online_minutes * 60,
        stalled_s=settings.stalled_minutes * 60,
    )


_basic = HTTPBasic(realm="study admin", auto_error=False)
BASIC_CHALLENGE = {"WWW-Authenticate": 'Basic realm="study admin"'}


class SignInRequired(Exception):
    """A dashboard page was asked for without a sign-in: the handler sends the login page."""

    def __init__(self, next_path: str) -> None:
        super().__init__(next_path)
        self.next_path = next_path


def admin_password(settings: Settings) -> str:
    """The dashboard password; 503 when none is configured."""
    if settings.admin_password is None:
        raise HTTPException(
            status.HTTP_503_SERVICE_UNAVAILABLE,
            "no admin password is configured (STUDY_ADMIN_PASSWORD)",
        )
    return settings.admin_password.get_secret_value()


async def signed_in(
    request: HTTPConnection, signer: SessionSigner, db: Database
) -> AdminSession | None:
    """The dashboard session of the request's cookie, if any (looked up in the database)."""
    cookie = request.cookies.get(COOKIE_NAME)
    if not cookie:
        return None
    return await db.run(lambda: signer.check(cookie, now=utcnow()))


def basic_ok(credentials: HTTPBasicCredentials | None, password: str) -> bool:
    """HTTP Basic as user 'admin' with the dashboard password (both compared in constant time)."""
    if credentials is None:
        return False
    good_user = secrets.compare_digest(credentials.username.encode(), ADMIN_USER.encode())
    return password_matches(credentials.password, password) and good_user


async def require_admin(
    request: Request,
    settings: SettingsDep,
    signer: SignerDep,
    db: DatabaseDep,
    credentials: Annotated[HTTPBasicCredentials | None, Depends(_basic)],
) -> AdminSession | None:
    """The API's guard: a dashboard session, or HTTP Basic as 'admin' (scripts); else 401.

    Returns the session (None for Basic); state-changing requests with a session must carry
    its CSRF token (see `require_csrf`).
    """
    password = admin_password(settings)
    session = await signed_in(request, signer, db)
    if session is not None:
        return session
    if credentials is None:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "admin sign-in required", BASIC_CHALLENGE)
    wait = sign_in_wait_s(request)
    if wait > 0:
        seconds = retry_after(wait)
        raise HTTPException(
            status.HTTP_429_TOO_MANY_REQUESTS,
            f"too many wrong passwords from this network; try again in {seconds} s",
            headers={"Retry-After": str(seconds)},
        )
    if not basic_ok(credentials, password):
        sign_in_failed(request)
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED, "wrong admin user or password", BASIC_CHALLENGE
        )
    return None


async def require_admin_page(
    request: Request, settings: SettingsDep, signer: SignerDep, db: DatabaseDep
) -> AdminSession:
    """The dashboard pages' guard: a session, else the login page (no Basic: forms need CSRF)."""
    admin_password(settings)
    session = await signed_in(request, signer, db)
    if session is None:
        path = request.url.path
        query = request.url.query
        raise SignInRequired(path + (f"?{query}" if query else ""))
    return session


async def require_csrf(
    request: Request, session: Annotated[AdminSession | None, Depends(require_admin)]
) -> None:
    """A state-changing API request with a session carries its CSRF token in X-CSRF-Token."""
    if session is not None and not csrf_matches(session, request.headers.get(CSRF_HEADER)):
        raise HTTPException(
            status.HTTP_403_FORBIDDEN,
            f"missing or wrong CSRF token (send the page's token in the {CSRF_HEADER} header)",
        )


async def require_page_csrf(request: Request, session: AdminPageDep) -> None:
    """Every dashboard form POST carries the session's CSRF token in its hidden field."""
    form = await request.form()
    given = form.get(CSRF_FIELD)
    if not isinstance(given, str) or not csrf_matches(session, given):
        raise HTTPException(
            status.HTTP_403_FORBIDDEN,
            "this form had expired or did not come from the dashboard; reload the page and retry",
        )


AdminDep = Depends(require_admin)
AdminPageDep = Annotated[AdminSession, Depends(require_admin_page)]
CsrfDep = Depends(require_csrf)
PageCsrfDep = Depends(require_page_csrf)
