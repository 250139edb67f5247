"""The participant's REST API: enrol, read the current step, play, rank, answer the other steps."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request, Response, status

from app.api.deps import (
    HubDep,
    ParticipantDep,
    PicksDep,
    RuntimeDep,
    SessionDep,
    SettingsDep,
)
from app.schemas import (
    AnswerOut,
    AnswerRequest,
    DraftRequest,
    Enrolled,
    EnrolRequest,
    ParticipantState,
    PlayRequest,
    RankingOut,
    RankingRequest,
)
from app.study import service

router = APIRouter(prefix="/api/participants", tags=["participants"])

RETRY_RESPONSE: dict[int | str, dict[str, Any]] = {
    200: {"description": "Already stored (a retried request): the stored row."}
}


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=Enrolled,
    responses={200: {"description": "The link's external id enrolled before: resumed."}},
)
def enrol(
    body: EnrolRequest,
    request: Request,
    response: Response,
    session: SessionDep,
    runtime: RuntimeDep,
    settings: SettingsDep,
) -> Enrolled:
    """Create a participant and store their complete schedule (or resume by external id)."""
    participant, created = service.enrol(
        session,
        runtime=runtime,
        url_params=body.url_params,
        user_agent=request.headers.get("user-agent", "")[:512] or None,
    )
    if not created:
        response.status_code = status.HTTP_200_OK
    return Enrolled(
        token=participant.token,
        study_url=f"{settings.base_url}/study/{participant.token}",
        viewer_url=f"{settings.base_url}/viewer/{participant.token}",
    )


def _state(session, runtime, hub, picks, participant) -> dict[str, Any]:  # type: ignore[no-untyped-def]
    return service.participant_state(
        session,
        runtime=runtime,
        hub=hub,
        participant=participant,
        picks=picks.recent(participant.token),
    )


@router.get("/{token}", response_model=ParticipantState)
def read_state(
    participant: ParticipantDep,
    session: SessionDep,
    runtime: RuntimeDep,
    hub: HubDep,
    picks: PicksDep,
) -> dict[str, Any]:
    """The participant's current step, its texts, progress, playback status and 3D clicks."""
    return _state(session, runtime, hub, picks, participant)


@router.post("/{token}/play", status_code=status.HTTP_202_ACCEPTED, response_model=ParticipantState)
def play_section(
    body: PlayRequest,
    participant: ParticipantDep,
    session: SessionDep,
    runtime: RuntimeDep,
    hub: HubDep,
    picks: PicksDep,
) -> dict[str, Any]:
    """Play the section due now in the participant's 3D view (once a view is attached)."""
    service.request_play(
        session,
        runtime=runtime,
        hub=hub,
        participant=participant,
        trial=body.trial,
        section=body.section,
    )
    return _state(session, runtime, hub, picks, participant)


@router.post(
    "/{token}/rankings",
    status_code=status.HTTP_201_CREATED,
    response_model=RankingOut,
    responses=RETRY_RESPONSE,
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
        idempotency_key=body.idempotency_key,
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


@router.post("/{token}/draft", status_code=status.HTTP_204_NO_CONTENT)
def show_draft(
    body: DraftRequest, participant: ParticipantDep, runtime: RuntimeDep, hub: HubDep
) -> Response:
    """Show the ranking being made as rank badges over the objects in the 3D view (not stored)."""
    service.validate_draft(runtime, participant, body.ranking)
    hub.show_ranking(participant.token, body.ranking)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post(
    "/{token}/answers",
    status_code=status.HTTP_201_CREATED,
    response_model=AnswerOut,
    responses=RETRY_RESPONSE,
)
def submit_answer(
    body: AnswerRequest,
    response: Response,
    participant: ParticipantDep,
    session: SessionDep,
    runtime: RuntimeDep,
) -> AnswerOut:
    """Answer the current non-trial step: consent, check, instructions, a question, demographics."""
    row, created = service.submit_answer(
        session,
        runtime=runtime,
        participant=participant,
        step_index=body.step,
        value=body.value,
        idempotency_key=body.idempotency_key,
        client_response_time_ms=body.client_response_time_ms,
    )
    if not created:
        response.status_code = status.HTTP_200_OK
    return AnswerOut(
        step=row.step_index,
        kind=row.kind,
        value=row.value,
        submitted_at=row.submitted_at,
        response_time_ms=row.response_time_ms,
    )
