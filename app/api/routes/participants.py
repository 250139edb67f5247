"""The participant's REST API: enrol, read the current step, play a section, submit a ranking."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response, status

from app.api.deps import HubDep, ParticipantDep, RuntimeDep, SessionDep, SettingsDep
from app.schemas import (
    Enrolled,
    EnrolRequest,
    ParticipantState,
    PlayRequest,
    RankingOut,
    RankingRequest,
)
from app.study import service

router = APIRouter(prefix="/api/participants", tags=["participants"])


@router.post("", status_code=status.HTTP_201_CREATED, response_model=Enrolled)
def enrol(
    body: EnrolRequest,
    request: Request,
    session: SessionDep,
    runtime: RuntimeDep,
    settings: SettingsDep,
) -> Enrolled:
    """Create a participant and store their complete schedule."""
    participant = service.enrol(
        session,
        runtime=runtime,
        url_params=body.url_params,
        user_agent=request.headers.get("user-agent", "")[:512] or None,
    )
    return Enrolled(
        token=participant.token,
        study_url=f"{settings.base_url}/study/{participant.token}",
        viewer_url=f"{settings.base_url}/viewer/{participant.token}",
    )


@router.get("/{token}", response_model=ParticipantState)
def read_state(
    participant: ParticipantDep, session: SessionDep, runtime: RuntimeDep, hub: HubDep
) -> dict:
    """The participant's current step, progress and playback status."""
    return service.participant_state(session, runtime=runtime, hub=hub, participant=participant)


@router.post("/{token}/play", status_code=status.HTTP_202_ACCEPTED, response_model=ParticipantState)
def play_section(
    body: PlayRequest,
    participant: ParticipantDep,
    session: SessionDep,
    runtime: RuntimeDep,
    hub: HubDep,
) -> dict:
    """Play the section due now in the participant's 3D view (once a view is attached)."""
    service.request_play(
        session,
        runtime=runtime,
        hub=hub,
        participant=participant,
        trial=body.trial,
        section=body.section,
    )
    return service.participant_state(session, runtime=runtime, hub=hub, participant=participant)


@router.post(
    "/{token}/rankings",
    status_code=status.HTTP_201_CREATED,
    response_model=RankingOut,
    responses={200: {"description": "The same ranking was already stored (a retried request)."}},
)
def submit_ranking(
    body: RankingRequest,
    response: Response,
    participant: ParticipantDep,
    session: SessionDep,
    runtime: RuntimeDep,
) -> RankingOut:
    """Store the ranking of the objects after the section just played."""
    row, created = service.submit_ranking(
        session,
        runtime=runtime,
        participant=participant,
        trial=body.trial,
        section=body.section,
        ranking=body.ranking,
        client_response_time_ms=body.client_response_time_ms,
    )
    if not created:
        response.status_code = status.HTTP_200_OK
    return RankingOut(
        trial=body.trial,
        section=row.section,
        ranking=row.ranking,
        submitted_at=row.submitted_at,
        response_time_ms=row.response_time_ms,
    )
