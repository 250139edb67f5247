"""Dependency aliases shared by the routes."""

from __future__ import annotations

import secrets
from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPBasic, HTTPBasicCredentials
from sqlalchemy.orm import Session

from app import crud
from app.core.config import Settings
from app.models import Participant
from app.study.runtime import StudyRuntime
from app.viewer.hub import PlaybackHub
from app.viewer.picks import PickBoard

ADMIN_USER = "admin"


def get_session(request: Request) -> Iterator[Session]:
    """One transaction per request: committed when the route returns, rolled back on error."""
    session = request.app.state.session_factory()
    try:
        yield session
        session.commit()
    except BaseException:
        session.rollback()
        raise
    finally:
        session.close()


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_runtime(request: Request) -> StudyRuntime:
    return request.app.state.runtime


def get_hub(request: Request) -> PlaybackHub:
    return request.app.state.hub


# scope="function": the commit happens before the response is sent, so a client that reads
# right after a write always sees it.
def get_picks(request: Request) -> PickBoard:
    return request.app.state.picks


SessionDep = Annotated[Session, Depends(get_session, scope="function")]
SettingsDep = Annotated[Settings, Depends(get_settings)]
RuntimeDep = Annotated[StudyRuntime, Depends(get_runtime)]
HubDep = Annotated[PlaybackHub, Depends(get_hub)]
PicksDep = Annotated[PickBoard, Depends(get_picks)]


def get_participant(token: str, session: SessionDep) -> Participant:
    """The participant of the token in the path; 404 for an unknown token."""
    participant = crud.get_participant_for_update(session, token=token)
    if participant is None:
        raise HTTPException(status.HTTP_404_NOT_FOUND, "unknown participant token")
    return participant


ParticipantDep = Annotated[Participant, Depends(get_participant)]

_basic = HTTPBasic(realm="study admin", auto_error=False)


def require_admin(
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
