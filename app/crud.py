"""Data access: keyword-only functions, one transaction owned by the caller."""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from typing import Any

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session, selectinload

from app.models import Answer, Event, Participant, Ranking, SectionPlay, Trial, utcnow
from app.study.assignment import TrialSpec


def create_participant(
    session: Session,
    *,
    token: str,
    seed: int,
    study_hash: str,
    schedule: Sequence[TrialSpec],
    block_order: list[str],
    kind: str,
    external_id: str | None,
    url_params: dict[str, Any],
    user_agent: str | None,
) -> Participant:
    """Insert a participant together with their complete trial schedule."""
    participant = Participant(
        token=token,
        seed=seed,
        study_hash=study_hash,
        url_params=url_params,
        user_agent=user_agent,
        step_index=0,
        step_started_at=utcnow(),
        kind=kind,
        external_id=external_id,
        block_order=block_order,
        status="active",
        trials=[
            Trial(
                position=spec.position,
                setup=spec.block,
                target_id=spec.target_id,
                planner=spec.planner,
                is_practice=spec.is_practice,
            )
            for spec in schedule
        ],
    )
    session.add(participant)
    session.flush()
    return participant


def get_participant(session: Session, *, token: str) -> Participant | None:
    """The participant with this token, their trials loaded, or None."""
    return session.scalars(
        select(Participant)
        .where(Participant.token == token)
        .options(selectinload(Participant.trials))
    ).one_or_none()


def get_participant_by_external_id(session: Session, *, external_id: str) -> Participant | None:
    """The participant enrolled under this recruitment id, or None."""
    return session.scalars(
        select(Participant)
        .where(Participant.external_id == external_id)
        .options(selectinload(Participant.trials))
    ).one_or_none()


def completed_block_orders(session: Session, *, kind: str) -> dict[tuple[str, ...], int]:
    """How many participants of this kind completed the study with each block order."""
    counts: dict[tuple[str, ...], int] = {}
    rows = session.scalars(
        select(Participant.block_order).where(
            Participant.kind == kind, Participant.status == "completed"
        )
    )
    for order in rows:
        key = tuple(order)
        counts[key] = counts.get(key, 0) + 1
    return counts


def get_answer(session: Session, *, participant_id: int, step_index: int) -> Answer | None:
    """The stored answer of one step, or None."""
    return session.scalars(
        select(Answer).where(
            Answer.participant_id == participant_id, Answer.step_index == step_index
        )
    ).one_or_none()


def create_answer(
    session: Session,
    *,
    participant_id: int,
    step_index: int,
    kind: str,
    item: str | None,
    value: dict[str, Any],
    submitted_at: datetime,
    response_time_ms: int,
    client_response_time_ms: int | None,
    idempotency_key: str | None,
) -> Answer:
    """Store the answer of a non-trial step."""
    row = Answer(
        participant_id=participant_id,
        step_index=step_index,
        kind=kind,
        item=item,
        value=value,
        submitted_at=submitted_at,
        response_time_ms=response_time_ms,
        client_response_time_ms=client_response_time_ms,
        idempotency_key=idempotency_key,
    )
    session.add(row)
    session.flush()
    return row


def list_answers(session: Session, *, participant_id: int) -> list[Answer]:
    """The participant's answers in step order."""
    return list(
        session.scalars(
            select(Answer)
            .where(Answer.participant_id == participant_id)
            .order_by(Answer.step_index)
        )
    )


def get_participant_for_update(session: Session, *, token: str) -> Participant | None:
    """Like get_participant, but locks the row (PostgreSQL) so concurrent steps serialise."""
    return session.scalars(
        select(Participant)
        .where(Participant.token == token)
        .options(selectinload(Participant.trials))
        .with_for_update()
    ).one_or_none()


def get_play(session: Session, *, trial_id: int, section: int) -> SectionPlay | None:
    """The playback row of this trial's section, or None."""
    return session.scalars(
        select(SectionPlay).where(SectionPlay.trial_id == trial_id, SectionPlay.section == section)
    ).one_or_none()


def create_play(session: Session, *, trial_id: int, section: int) -> SectionPlay:
    """Record that a section's playback was requested."""
    play = SectionPlay(trial_id=trial_id, section=section, requested_at=utcnow())
    session.add(play)
    session.flush()
    return play


def get_ranking(session: Session, *, trial_id: int, section: int) -> Ranking | None:
    """The stored ranking of this trial's section, or None."""
    return session.scalars(
        select(Ranking).where(Ranking.trial_id == trial_id, Ranking.section == section)
    ).one_or_none()


def create_ranking(
    session: Session,
    *,
    trial_id: int,
    section: int,
    ranking: list[int],
    submitted_at: datetime,
    response_time_ms: int,
    client_response_time_ms: int | None,
    idempotency_key: str | None = None,
) -> Ranking:
    """Store a ranking with its server timestamp and response time."""
    row = Ranking(
        trial_id=trial_id,
        section=section,
        ranking=ranking,
        submitted_at=submitted_at,
        response_time_ms=response_time_ms,
        client_response_time_ms=client_response_time_ms,
        idempotency_key=idempotency_key,
    )
    session.add(row)
    session.flush()
    return row


def add_event(
    session: Session, *, participant_id: int, kind: str, detail: dict[str, Any] | None = None
) -> Event:
    """Append one event to the participant's log."""
    event = Event(participant_id=participant_id, kind=kind, detail=detail or {}, at=utcnow())
    session.add(event)
    session.flush()
    return event


def delete_unfinished_plays(session: Session) -> list[SectionPlay]:
    """Remove playbacks that never ended (server stopped mid-section) so they can be replayed."""
    plays = list(
        session.scalars(
            select(SectionPlay)
            .where(SectionPlay.ended_at.is_(None))
            .options(selectinload(SectionPlay.trial))
        )
    )
    if plays:
        session.execute(delete(SectionPlay).where(SectionPlay.id.in_([p.id for p in plays])))
    return plays


def list_participants(session: Session) -> list[Participant]:
    """All participants with trials, rankings and plays, newest first."""
    return list(
        session.scalars(
            select(Participant)
            .order_by(Participant.id.desc())
            .options(
                selectinload(Participant.trials).selectinload(Trial.rankings),
                selectinload(Participant.trials).selectinload(Trial.plays),
            )
        )
    )


def count_participants(session: Session) -> tuple[int, int]:
    """(enrolled, completed) participant counts."""
    enrolled = session.scalar(select(func.count(Participant.id))) or 0
    completed = (
        session.scalar(select(func.count(Participant.id)).where(Participant.status == "completed"))
        or 0
    )
    return enrolled, completed
