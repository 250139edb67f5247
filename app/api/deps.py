"""Dependency aliases shared by the routes."""

from __future__ import annotations

import math
import secrets
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPBasic, HTTPBasicCredentials
from sqlalchemy import Row
from sqlalchemy.orm import Session

from app import crud
from app.core.config import Settings
from app.core.db import Database
from app.study.runtime import StudyRuntime
from app.viewer.hub import PlaybackHub
from app.viewer.picks import PickBoard

ADMIN_USER = "admin"


# The app's shared objects. `async` so FastAPI resolves them on the event loop: a plain `def`
# dependency costs a hop to the thread pool on every request.
async def get_database(request: Request) -> Database:
    return request.app.state.db


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_runtime(request: Request) -> StudyRuntime:
    return request.app.state.runtime


async def get_hub(request: Request) -> PlaybackHub:
    return request.app.state.hub


async def get_picks(request: Request) -> PickBoard:
    return request.app.state.picks


DatabaseDep = Annotated[Database, Depends(get_database)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
RuntimeDep = Annotated[StudyRuntime, Depends(get_runtime)]
HubDep = Annotated[PlaybackHub, Depends(get_hub)]
PicksDep = Annotated[PickBoard, Depends(get_picks)]


def enrol_wait_s(request: Request) -> float:
    """0 if this client may enrol someone now, else the seconds to wait (rate limit)."""
    limiter = request.app.state.enrol_limiter
    if limiter is None:
        return 0.0
    return limiter.acquire(request.client.host if request.client else "unknown")


def too_many_enrolments(wait_s: float) -> HTTPException:
    """The 429 for a client that enrolled too many people in a short time."""
    seconds = max(1, math.ceil(wait_s))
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


def participant_or_404(session: Session, token: str, *, for_update: bool = False) -> Row:
    """The participant of the token in the path (step columns); 404 for an unknown token.

    `for_update` locks the row (PostgreSQL) for a transaction that writes next.
    """
    participant = crud.get_participant_row(session, token=token, for_update=for_update)
    if participant is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, "unknown participant token")
    return participant


_basic = HTTPBasic(realm="study admin", auto_error=False)


async def require_admin(
    settings: SettingsDep,
    credentials: Annotated[HTTPBasicCredentials | None, Depends(_basic)],
) -> None:
    """HTTP Basic auth as user 'admin' with STUDY_ADMIN_PASSWORD."""
    challenge = {"WWW-Authenticate": 'Basic realm="study admin"'}
    if settings.admin_password is None:
        raise HTTPException(
            status.HTTP_503_SERVICE_UNAVAILABLE,
            "no admin password is configured (STUDY_ADMIN_PASSWORD)",
        )
    if credentials is None:
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "admin login required", challenge)
    good_user = secrets.compare_digest(credentials.username.encode(), ADMIN_USER.encode())
    good_password = secrets.compare_digest(
        credentials.password.encode(), settings.admin_password.get_secret_value().encode()
    )
    if not (good_user and good_password):
        raise HTTPException(status.HTTP_401_UNAUTHORIZED, "wrong admin user or password", challenge)


AdminDep = Depends(require_admin)
