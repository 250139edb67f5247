"""Enrolment: a new participant gets a token, a seed and their whole schedule at once."""

from __future__ import annotations

import secrets
from collections.abc import Mapping
from datetime import UTC, datetime

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from app import crud
from app.study.assignment import assign_schedule
from app.study.errors import EnrolmentRefused, NotEnrolling
from app.study.runtime import StudyRuntime
from app.vocabulary import ParticipantKind, StudyState

TOKEN_BYTES = 24  # 192 bits: unguessable participant links
SEED_MAX = 2**31 - 1
# Link parameters that identify a person across visits (first one present wins).
EXTERNAL_ID_PARAMS = ("PROLIFIC_PID", "participant_label")
PILOT_PARAM = "pilot"
SIMULATED_PARAM = "simulated"  # the link of `python -m app simulate`'s participants
TRUE_WORDS = frozenset({"1", "true", "yes"})


def new_token() -> str:
    """An unguessable URL-safe participant token."""
    return secrets.token_urlsafe(TOKEN_BYTES)


def external_id_of(url_params: Mapping[str, str], required: str | None = None) -> str | None:
    """The recruitment platform's id of the person, if the link carries one.

    With `required` (STUDY_REQUIRE_EXTERNAL_ID) only that parameter counts.
    """
    for name in (required,) if required else EXTERNAL_ID_PARAMS:
        value = url_params.get(name, "").strip()
        if value:
            return f"{name}:{value}"
    return None


def kind_of(url_params: Mapping[str, str]) -> ParticipantKind:
    """ "simulated" or "pilot" when the link says so (simulated=1, pilot=1), else "live"."""
    if url_params.get(SIMULATED_PARAM, "").lower() in TRUE_WORDS:
        return ParticipantKind.SIMULATED
    pilot = url_params.get(PILOT_PARAM, "").lower() in TRUE_WORDS
    return ParticipantKind.PILOT if pilot else ParticipantKind.LIVE


def check_enrolling(session: Session, *, quota_seen_after: datetime | None) -> None:
    """NotEnrolling unless the study is open and below its live quota."""
    control = crud.get_study_control(session)
    if control is None:
        return
    if control.state == StudyState.PAUSED:
        raise NotEnrolling(
            "the study is paused at the moment and takes no new participants; please try "
            "again later",
            title="The study is paused",
        )
    if control.state == StudyState.CLOSED:
        raise NotEnrolling(
            "the study has closed and takes no new participants; thank you for your interest",
            title="The study has closed",
        )
    if control.quota is not None:
        seen_after = quota_seen_after or datetime.min.replace(tzinfo=UTC)
        taken = crud.count_toward_quota(session, kind=ParticipantKind.LIVE, seen_after=seen_after)
        if taken >= control.quota:
            raise NotEnrolling(
                "the study has all the participants it needs right now; thank you for your "
                "interest",
                title="The study is full",
            )


def enrol(
    session: Session,
    *,
    runtime: StudyRuntime,
    url_params: dict[str, str],
    user_agent: str | None,
    kind: str | None = None,
    require_param: str | None = None,
    quota_seen_after: datetime | None = None,
) -> tuple[str, bool]:
    """Create a participant with a fresh seed and their complete schedule; (token, created).

    A link whose external id (PROLIFIC_PID, participant_label) already enrolled resumes that
    participant instead. With `require_param`, a link without that parameter is refused. New
    live participants are refused while the study is paused or closed or its quota is reached
    (participants in progress count when seen after `quota_seen_after`); pilots and simulated
    participants are not, so a study can be piloted before it opens.
    """
    external_id = external_id_of(url_params, require_param)
    if require_param and external_id is None:
        raise EnrolmentRefused(
            f"this study link is incomplete (it has no {require_param}); please open the study "
            "from the recruitment platform's page"
        )
    if external_id is not None:
        existing = crud.get_participant_row_by_external_id(session, external_id=external_id)
        if existing is not None:
            crud.add_event(session, participant_id=existing.id, kind="resumed_by_link")
            return existing.token, False
    kind = kind or kind_of(url_params)
    if kind == ParticipantKind.LIVE:
        check_enrolling(session, quota_seen_after=quota_seen_after)
    seed = secrets.randbelow(SEED_MAX)
    completed = crud.completed_block_orders(session, kind=kind)
    schedule = assign_schedule(runtime.definition, seed, completed)
    token = new_token()
    try:
        with session.begin_nested():  # a concurrent enrolment of the same id wins the race
            participant_id = crud.create_participant(
                session,
                token=token,
                seed=seed,
                study_hash=runtime.definition.hash,
                trials=[
                    {
                        "position": spec.position,
                        "block": spec.block,
                        "target_id": spec.target_id,
                        "planner": spec.planner,
                        "is_practice": spec.is_practice,
                    }
                    for spec in schedule.trials
                ],
                block_order=list(schedule.block_order),
                kind=kind,
                external_id=external_id,
                url_params=url_params,
                user_agent=user_agent,
            )
    except IntegrityError:
        winner = crud.get_participant_row_by_external_id(session, external_id=external_id or "")
        if winner is None:
            raise
        return winner.token, False
    crud.add_event(
        session,
        participant_id=participant_id,
        kind="enrolled",
        detail={"seed": seed, "block_order": list(schedule.block_order), "kind": kind},
    )
    return token, True
