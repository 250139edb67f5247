"""The participant's REST API: enrol, read the current step, play, rank, answer the other steps.

Each route runs one short transaction: reads take no locks, writes take the write lock (SQLite)
or the participant's row (PostgreSQL) up front. Nothing waits while a transaction is open.

The routes are `async` and hand their database work to `Database.run` in one piece: on the
event loop for SQLite, on a worker thread for PostgreSQL (see app/core/db.py).
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request, Response, status
from sqlalchemy.orm import Session

from app import crud
from app.api.deps import (
    DatabaseDep,
    EnrolGuardDep,
    HeartbeatsDep,
    HubDep,
    LinkKeyDep,
    PicksDep,
    RuntimeDep,
    SettingsDep,
    participant_or_404,
    run_write,
    unknown_token,
)
from app.api.resume import keep_resume_secret, resume_secret
from app.core.db import Database, DatabaseBusy
from app.models import utcnow
from app.schemas import (
    SUBMISSION_CONFLICT,
    AnswerOut,
    AnswerRequest,
    DraftRequest,
    Enrolled,
    EnrolRequest,
    ErrorOut,
    ParticipantState,
    PlayRequest,
    RankingOut,
    RankingRequest,
    error_responses,
)
from app.study import enrolment, page, steps
from app.study.heartbeat import Heartbeats
from app.study.runtime import StudyRuntime
from app.viewer.hub import PlaybackHub
from app.viewer.picks import PickBoard

router = APIRouter(
    prefix="/api/participants",
    tags=["participants"],
    responses=error_responses(400, 404, 413, 422, 503),
)

RETRY_RESPONSE: dict[int | str, dict[str, Any]] = {
    200: {"description": "Already stored (a retried request): the stored row."}
}
USER_AGENT_MAX = 512


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    response_model=Enrolled,
    responses={
        200: {
            "description": "The link's external id enrolled before, with this resume secret: "
            "resumed."
        },
        **error_responses(403, 429),
        409: {
            "model": ErrorOut,
            "description": "The link's external id has started the study with another resume "
            "secret (another browser): refused, nothing of that participant is sent.",
        },
    },
)
async def enrol(
    body: EnrolRequest,
    request: Request,
    response: Response,
    db: DatabaseDep,
    runtime: RuntimeDep,
    settings: SettingsDep,
    link_key: LinkKeyDep,
    _guard: EnrolGuardDep,
) -> Enrolled:
    """Create a participant and store their complete schedule (or resume by external id).

    Resuming by a link's external id needs the secret of whoever enrolled it: `resume_key`
    (API clients choose one and send it again), or the browser's resume cookie (set here when
    neither is sent). Anyone else with the id gets a 409 and nothing of that participant.
    """
    if body.resume_key is not None:
        secret, new_cookie = body.resume_key, False
    else:
        secret, new_cookie = resume_secret(request)

    user_agent = request.headers.get("user-agent", "")[:USER_AGENT_MAX] or None
    token, created = await run_write(
        db,
        lambda session: enrolment.enrol(
            session,
            runtime=runtime,
            url_params=body.url_params,
            user_agent=user_agent,
            resume_secret=secret,
            link_key=link_key,
            require_param=settings.require_external_id,
            seen_after=settings.stalled_before(utcnow()),
        ),
    )
    if new_cookie:
        keep_resume_secret(response, secret, settings)
    if not created:
        response.status_code = status.HTTP_200_OK
    return Enrolled(
        token=token,
        study_url=f"{settings.base_url}/study/{token}",
        viewer_url=f"{settings.base_url}/viewer/{token}",
    )


def _state_or_404(
    session: Session,
    runtime: StudyRuntime,
    hub: PlaybackHub,
    picks: PickBoard,
    token: str,
    process: str,
) -> ParticipantState:
    state = page.participant_state(
        session,
        steps=runtime.steps,
        pages=runtime.pages,
        token=token,
        viewers=hub.viewer_count(token),
        picks=picks.recent(token),
        process=process,
    )
    if state is None:
        raise unknown_token()
    return state


@router.get("/{token}", response_model=ParticipantState)
async def read_state(
    token: str,
    db: DatabaseDep,
    runtime: RuntimeDep,
    hub: HubDep,
    picks: PicksDep,
    heartbeats: HeartbeatsDep,
    settings: SettingsDep,
) -> ParticipantState:
    """The participant's current step, its texts, progress, playback status and 3D clicks."""
    process = settings.process

    def read() -> ParticipantState:
        with db.read() as session:
            return _state_or_404(session, runtime, hub, picks, token, process)

    state = await db.run(read)
    if heartbeats.due(token):
        await _persist_heartbeat(db, heartbeats, token)
    return state


async def _persist_heartbeat(db: Database, heartbeats: Heartbeats, token: str) -> None:
    """Write that the page was seen; a busy database only delays it to the next poll."""

    try:
        await run_write(db, lambda session: crud.set_last_seen(session, token=token, at=utcnow()))
    except DatabaseBusy:
        heartbeats.forget(token)


@router.post(
    "/{token}/play",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=ParticipantState,
    responses=error_responses(409),
)
async def play_section(
    token: str,
    body: PlayRequest,
    db: DatabaseDep,
    runtime: RuntimeDep,
    hub: HubDep,
    picks: PicksDep,
    settings: SettingsDep,
) -> ParticipantState:
    """Play the section due now in the participant's 3D view (once a view is attached)."""
    process = settings.process

    def write(session: Session) -> tuple[steps.PlayOrder | None, ParticipantState]:
        participant = participant_or_404(session, token, for_update=True)
        order = steps.request_play(
            session,
            runtime=runtime,
            participant=participant,
            position=body.trial,
            section=body.section,
            process=process,
        )
        return order, _state_or_404(session, runtime, hub, picks, token, process)

    order, state = await run_write(db, write)
    if order is not None:  # committed: the player may store its milestones now
        await db.run(lambda: steps.start_playback(hub, order))
    return state


@router.post(
    "/{token}/rankings",
    status_code=status.HTTP_201_CREATED,
    response_model=RankingOut,
    responses={**RETRY_RESPONSE, **SUBMISSION_CONFLICT},
)
async def submit_ranking(
    token: str, body: RankingRequest, response: Response, db: DatabaseDep, runtime: RuntimeDep
) -> RankingOut:
    """Store the ranking of the objects after the section just played."""

    def write(session: Session) -> steps.Stored:
        return steps.submit_ranking(
            session,
            runtime=runtime,
            participant=participant_or_404(session, token, for_update=True),
            position=body.trial,
            section=body.section,
            ranking=body.ranking,
            client_response_time_ms=body.client_response_time_ms,
            idempotency_key=body.idempotency_key,
        )

    stored = await run_write(db, write)
    if not stored.created:
        response.status_code = status.HTTP_200_OK
    return RankingOut(**stored.fields)


@router.post(
    "/{token}/draft", status_code=status.HTTP_204_NO_CONTENT, responses=error_responses(409)
)
async def show_draft(
    token: str, body: DraftRequest, db: DatabaseDep, runtime: RuntimeDep, hub: HubDep
) -> Response:
    """Show the ranking being made as rank badges over the objects in the 3D view (not stored)."""

    def show() -> None:
        with db.read() as session:
            participant = participant_or_404(session, token)
            steps.validate_draft(session, runtime, participant, body.ranking)
        hub.show_ranking(token, body.ranking)

    await db.run(show)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.post(
    "/{token}/answers",
    status_code=status.HTTP_201_CREATED,
    response_model=AnswerOut,
    responses={**RETRY_RESPONSE, **SUBMISSION_CONFLICT},
)
async def submit_answer(
    token: str, body: AnswerRequest, response: Response, db: DatabaseDep, runtime: RuntimeDep
) -> AnswerOut:
    """Answer the current non-trial step: consent, check, instructions, a question, demographics."""

    def write(session: Session) -> steps.Stored:
        return steps.submit_answer(
            session,
            runtime=runtime,
            participant=participant_or_404(session, token, for_update=True),
            step_index=body.step,
            value=body.value,
            idempotency_key=body.idempotency_key,
            client_response_time_ms=body.client_response_time_ms,
        )

    stored = await run_write(db, write)
    if not stored.created:
        response.status_code = status.HTTP_200_OK
    return AnswerOut(**stored.fields)
