"""Experimenter API (a dashboard session, or HTTP Basic as user 'admin' for scripts).

State-changing calls made with the dashboard's session cookie carry its CSRF token in the
X-CSRF-Token header; with HTTP Basic there is no cookie to forge, so none is needed.
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Annotated, Any
from urllib.parse import urlencode

from fastapi import APIRouter, HTTPException, Query, status
from pydantic import BaseModel, Field

from app import crud
from app.api.deps import (
    AdminDep,
    CsrfDep,
    DatabaseDep,
    LinkKeyDep,
    RuntimeDep,
    SettingsDep,
    overview_now,
    run_erasure,
    run_write,
)
from app.experimenter import actions
from app.models import Answer, Participant
from app.schemas import (
    AdminParticipantList,
    AdminParticipantOut,
    CompletersOut,
    ControlOut,
    ControlRequest,
    ErasureOut,
    KindErasureOut,
    OverviewOut,
    PlaybackOut,
    ReasonRequest,
    SignedLinksOut,
    error_responses,
)
from app.study.enrolment import signed_link_params
from app.vocabulary import ParticipantKind

router = APIRouter(
    prefix="/api/admin",
    tags=["admin"],
    dependencies=[AdminDep],
    responses=error_responses(401, 503),
)

PAGE_MAX = 1000


def participant_out(participant: Participant, answers: list[Answer]) -> AdminParticipantOut:
    """A participant with their schedule, playbacks, rankings and answers."""
    record = dict(
        token=participant.token,
        kind=participant.kind,
        status=participant.status,
        external_id=participant.external_id,
        block_order=list(participant.block_order),
        seed=participant.seed,
        study_hash=participant.study_hash,
        url_params=dict(participant.url_params or {}),
        step_index=participant.step_index,
        created_at=participant.created_at,
        completed_at=participant.completed_at,
        last_seen_at=participant.last_seen_at,
        excluded=participant.excluded_at is not None,
        exclusion_reason=participant.exclusion_reason,
        answers=[
            {
                "step": a.step_index,
                "kind": a.kind,
                "item": a.item,
                "value": a.value,
                "submitted_at": a.submitted_at,
                "response_time_ms": a.response_time_ms,
            }
            for a in answers
        ],
        trials=[
            {
                "position": trial.position,
                "is_practice": trial.is_practice,
                "block": trial.block,
                "target_id": trial.target_id,
                "planner": trial.planner,
                "plays": [
                    {
                        "section": play.section,
                        "requested_at": play.requested_at,
                        "started_at": play.started_at,
                        "ended_at": play.ended_at,
                    }
                    for play in trial.plays
                ],
                "rankings": [
                    {
                        "section": r.section,
                        "ranking": r.ranking,
                        "submitted_at": r.submitted_at,
                        "response_time_ms": r.response_time_ms,
                        "client_response_time_ms": r.client_response_time_ms,
                    }
                    for r in trial.rankings
                ],
            }
            for trial in participant.trials
        ],
    )
    return AdminParticipantOut.model_validate(record)


class PageQuery(BaseModel):
    model_config = {"extra": "forbid"}

    offset: int = Field(default=0, ge=0, le=10_000_000, description="Participants skipped")
    limit: int = Field(default=PAGE_MAX, ge=1, le=PAGE_MAX, description="Page size")


@router.get("/participants", response_model=AdminParticipantList)
async def list_participants(
    db: DatabaseDep, page_query: Annotated[PageQuery, Query()]
) -> AdminParticipantList:
    """Participants, newest first, a page at a time, with counts of enrolled and completed."""
    offset, limit = page_query.offset, page_query.limit

    def read() -> AdminParticipantList:
        with db.read() as session:
            enrolled, completed = crud.count_participants(session)
            page = crud.list_participants(session, offset=offset, limit=limit)
            answers = crud.answers_of(session, participant_ids=[p.id for p in page])
            return AdminParticipantList(
                enrolled=enrolled,
                completed=completed,
                total=enrolled,
                offset=offset,
                limit=limit,
                participants=[participant_out(p, answers.get(p.id, [])) for p in page],
            )

    return await db.run(read)


@router.get(
    "/participants/{token}", response_model=AdminParticipantOut, responses=error_responses(404)
)
async def read_participant(token: str, db: DatabaseDep) -> AdminParticipantOut:
    """One participant with schedule, playbacks, rankings and answers."""

    def read() -> AdminParticipantOut:
        with db.read() as session:
            found = crud.list_participants(session, tokens=[token])
            if not found:
                raise HTTPException(status.HTTP_404_NOT_FOUND, "no participant has this token")
            answers = crud.answers_of(session, participant_ids=[found[0].id])
            return participant_out(found[0], answers[found[0].id])

    return await db.run(read)


@router.get("/overview", response_model=OverviewOut)
async def study_overview(db: DatabaseDep, runtime: RuntimeDep, settings: SettingsDep) -> Any:
    """The dashboard's overview: funnel per kind, block-order balance, durations, drop-outs."""

    def read() -> dict[str, Any]:
        with db.read() as session:
            return asdict(overview_now(session, runtime=runtime, settings=settings))

    return await db.run(read)


ACTION_ERRORS = error_responses(400, 403, 404, 409, 422)


@router.post(
    "/participants/{token}/exclude",
    status_code=204,
    dependencies=[CsrfDep],
    responses=ACTION_ERRORS,
)
async def exclude(token: str, body: ReasonRequest, db: DatabaseDep) -> None:
    """Exclude a participant: kept in the data, flagged, out of analysis and balance counts."""
    await run_write(db, lambda s: actions.exclude(s, token=token, reason=body.reason))


@router.post(
    "/participants/{token}/include",
    status_code=204,
    dependencies=[CsrfDep],
    responses=ACTION_ERRORS,
)
async def include(token: str, body: ReasonRequest, db: DatabaseDep) -> None:
    """Include an excluded participant again."""
    await run_write(db, lambda s: actions.include(s, token=token, reason=body.reason))


@router.delete(
    "/participants/{token}",
    response_model=ErasureOut,
    dependencies=[CsrfDep],
    responses=ACTION_ERRORS,
)
async def erase(token: str, db: DatabaseDep) -> ErasureOut:
    """Erase every row of a participant (GDPR); the audit log keeps row counts only."""
    erasure = await run_erasure(db, lambda s: actions.erase(s, token=token))
    return ErasureOut(rows=erasure.rows)


@router.delete(
    "/participants",
    response_model=KindErasureOut,
    dependencies=[CsrfDep],
    responses=ACTION_ERRORS,
)
async def erase_kind(
    db: DatabaseDep,
    kind: Annotated[str, Query(max_length=16, description="simulated (the only kind offered)")],
) -> KindErasureOut:
    """Delete every simulated participant with all their rows, in one transaction."""
    if kind != ParticipantKind.SIMULATED:
        raise HTTPException(
            422,
            "only simulated participants are deleted all at once (kind=simulated); erase "
            "a live or pilot participant one by one, by token",
        )
    erasure = await run_erasure(db, actions.erase_simulated)
    return KindErasureOut(kind=kind, deleted=erasure.rows["participants"], rows=erasure.rows)


@router.get("/study/control", response_model=ControlOut)
async def get_control(db: DatabaseDep) -> Any:
    """Whether the study enrols (open, paused, closed) and its live quota."""

    def read() -> dict[str, Any]:
        with db.read() as session:
            return asdict(actions.get_control(session))

    return await db.run(read)


@router.put(
    "/study/control",
    response_model=ControlOut,
    dependencies=[CsrfDep],
    responses=error_responses(400, 403, 422),
)
async def put_control(body: ControlRequest, db: DatabaseDep) -> Any:
    """Open, pause or close the study and set (or clear, with null) the live quota."""
    control = await run_write(
        db, lambda s: actions.set_control(s, state=body.state, quota=body.quota)
    )
    return asdict(control)


@router.get("/study/playback", response_model=PlaybackOut)
async def playback(runtime: RuntimeDep, settings: SettingsDep) -> PlaybackOut:
    """The server's playback speed and the motion one participant watches (e.g. to tell how
    long simulated participants will take)."""
    motion = runtime.watch_seconds()
    return PlaybackOut(
        playback_speed=settings.playback_speed,
        motion_seconds=round(motion, 2),
        seconds_per_participant=round(motion / settings.playback_speed, 2),
    )


@router.get("/study/signed-links", response_model=SignedLinksOut)
async def signed_links(link_key: LinkKeyDep, settings: SettingsDep) -> SignedLinksOut:
    """Links that enrol pilots and simulated participants (in every state of the study, counted
    apart from live participants). Signed with the study's key: nobody else can make them."""
    pilot = signed_link_params(link_key, ParticipantKind.PILOT)
    simulated = signed_link_params(link_key, ParticipantKind.SIMULATED)
    return SignedLinksOut(
        pilot_url=f"{settings.base_url}/?{urlencode(pilot)}",
        simulated_url=f"{settings.base_url}/?{urlencode(simulated)}",
        pilot=pilot,
        simulated=simulated,
    )


@router.get("/completers", response_model=CompletersOut)
async def completers(db: DatabaseDep) -> CompletersOut:
    """External ids of completed live participants to approve on the recruitment platform."""

    def read() -> list[str]:
        with db.read() as s:
            return actions.completer_external_ids(s)

    return CompletersOut(external_ids=await db.run(read))
