"""Data access: keyword-only functions, one transaction owned by the caller.

The participant's steps (enrolment, plays, rankings, answers, events) are the server's hot path,
so they run as Core statements built once at import: a statement built per request, or the
ORM's unit of work, costs several times more than the database's own work. Rows come back as
`Row` tuples with attribute access (`row.step_index`). The experimenter's reads use the ORM.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from datetime import datetime
from typing import Any

from sqlalchemy import (
    CursorResult,
    Row,
    String,
    and_,
    bindparam,
    cast,
    delete,
    func,
    insert,
    or_,
    select,
    update,
)
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, selectinload

from app.models import (
    Answer,
    DashboardSession,
    Event,
    Participant,
    PowerRun,
    Ranking,
    SectionPlay,
    StudyControl,
    Trial,
    utcnow,
)
from app.vocabulary import EventKind, ParticipantStatus

# Participant columns the step machine works with (not the link parameters or the browser).
_STEP_COLUMNS = (
    Participant.id,
    Participant.token,
    Participant.step_index,
    Participant.status,
    Participant.study_hash,
    Participant.kind,
    Participant.step_started_at,
    Participant.completed_at,
)
_PARTICIPANT_BY_TOKEN = select(*_STEP_COLUMNS).where(Participant.token == bindparam("token"))
# Locks the row on PostgreSQL (SQLite's write transaction holds the whole database already).
_PARTICIPANT_BY_TOKEN_FOR_UPDATE = _PARTICIPANT_BY_TOKEN.with_for_update()
_PARTICIPANT_BY_EXTERNAL_ID = select(*_STEP_COLUMNS, Participant.resume_hash).where(
    Participant.external_id == bindparam("external_id")
)
_TRIAL = select(
    Trial.id, Trial.position, Trial.block, Trial.target_id, Trial.planner, Trial.is_practice
).where(
    Trial.participant_id == bindparam("participant_id"), Trial.position == bindparam("position")
)
_PLAY = select(
    SectionPlay.id,
    SectionPlay.section,
    SectionPlay.started_at,
    SectionPlay.ended_at,
    SectionPlay.process,
).where(SectionPlay.trial_id == bindparam("trial_id"), SectionPlay.section == bindparam("section"))
# The participant page's poll (the hottest path): its step, then its trial with the play of the
# section at hand (columns for the payload only).
_STEP_OF = select(Participant.step_index, Participant.status, Participant.id).where(
    Participant.token == bindparam("token")
)
_TRIAL_AND_PLAY = (
    select(
        Trial.block, Trial.is_practice, SectionPlay.id, SectionPlay.started_at, SectionPlay.process
    )
    .outerjoin(
        SectionPlay,
        and_(SectionPlay.trial_id == Trial.id, SectionPlay.section == bindparam("section")),
    )
    .where(
        Trial.participant_id == bindparam("participant_id"), Trial.position == bindparam("position")
    )
)
_PLAY_BY_ID = select(
    SectionPlay.id,
    SectionPlay.section,
    SectionPlay.started_at,
    SectionPlay.ended_at,
    SectionPlay.process,
    Trial.position,
    Trial.participant_id,
).join(Trial, Trial.id == SectionPlay.trial_id)
_RANKING = select(
    Ranking.id,
    Ranking.section,
    Ranking.ranking,
    Ranking.submitted_at,
    Ranking.response_time_ms,
    Ranking.idempotency_key,
).where(Ranking.trial_id == bindparam("trial_id"), Ranking.section == bindparam("section"))
_ANSWER = select(
    Answer.id,
    Answer.step_index,
    Answer.kind,
    Answer.value,
    Answer.submitted_at,
    Answer.response_time_ms,
    Answer.idempotency_key,
).where(
    Answer.participant_id == bindparam("participant_id"),
    Answer.step_index == bindparam("step_index"),
)
_INSERT_PARTICIPANT = insert(Participant)
_INSERT_TRIAL = insert(Trial)
_INSERT_PLAY = insert(SectionPlay)
_INSERT_RANKING = insert(Ranking)
_INSERT_ANSWER = insert(Answer)
_INSERT_EVENT = insert(Event)
_UNFINISHED_PLAYS = _PLAY_BY_ID.where(SectionPlay.ended_at.is_(None))
# (Bound parameters in SET clauses may not share a column's name.)
STUDY_CONTROL_ID = 1  # the one row of study_control
_SET_STEP = (
    update(Participant)
    .where(Participant.id == bindparam("participant_id"))
    .values(
        step_index=bindparam("new_step"),
        step_started_at=bindparam("new_step_started_at"),
        last_seen_at=bindparam("new_step_started_at"),
    )
)
_SET_LAST_SEEN = (
    update(Participant)
    .where(Participant.token == bindparam("participant_token"))
    .values(last_seen_at=bindparam("seen_at"))
)
_SET_STATUS = (
    update(Participant)
    .where(Participant.id == bindparam("participant_id"))
    .values(status=bindparam("new_status"), completed_at=bindparam("new_completed_at"))
)
_SET_PLAY_STARTED = (
    update(SectionPlay)
    .where(SectionPlay.id == bindparam("play_id"))
    .values(started_at=bindparam("at"))
)
_SET_PLAY_ENDED = (
    update(SectionPlay)
    .where(SectionPlay.id == bindparam("play_id"))
    .values(ended_at=bindparam("at"))
)
_DELETE_PLAY = delete(SectionPlay).where(SectionPlay.id == bindparam("play_id"))


def _new_id(result: CursorResult[Any]) -> int:
    key = result.inserted_primary_key
    assert key is not None, "an insert returns the new row's key"
    return int(key[0])


def create_participant(
    session: Session,
    *,
    token: str,
    seed: int,
    study_hash: str,
    trials: Sequence[Mapping[str, Any]],
    block_order: list[str],
    kind: str,
    external_id: str | None,
    url_params: dict[str, Any],
    user_agent: str | None,
    resume_hash: str | None = None,
) -> int:
    """Insert a participant together with their complete trial schedule; returns their id.

    `trials`: one mapping per trial with position, block, target_id, planner and is_practice.
    """
    connection = session.connection()
    now = utcnow()
    result = connection.execute(
        _INSERT_PARTICIPANT,
        {
            "token": token,
            "seed": seed,
            "study_hash": study_hash,
            "url_params": url_params,
            "user_agent": user_agent,
            "step_index": 0,
            "created_at": now,
            "step_started_at": now,
            "last_seen_at": now,
            "kind": kind,
            "external_id": external_id,
            "block_order": block_order,
            "status": ParticipantStatus.IN_PROGRESS,
            "resume_hash": resume_hash,
        },
    )
    participant_id = _new_id(result)
    if trials:
        connection.execute(
            _INSERT_TRIAL, [{**trial, "participant_id": participant_id} for trial in trials]
        )
    return participant_id


def get_participant_row(session: Session, *, token: str, for_update: bool = False) -> Row | None:
    """The participant with this token (step columns), or None.

    `for_update` locks the row (PostgreSQL) for a transaction that writes next, so one
    participant's steps serialise; reads never lock.
    """
    statement = _PARTICIPANT_BY_TOKEN_FOR_UPDATE if for_update else _PARTICIPANT_BY_TOKEN
    return session.connection().execute(statement, {"token": token}).one_or_none()


def get_participant_rows(
    session: Session, *, tokens: Sequence[str], for_update: bool = False
) -> dict[str, Row]:
    """The participants with these tokens (step columns), by token; see get_participant_row.

    Rows are locked in id order, so two transactions never wait for each other in a cycle.
    """
    if not tokens:
        return {}
    statement = (
        select(*_STEP_COLUMNS)
        .where(Participant.token.in_(sorted(set(tokens))))
        .order_by(Participant.id)
    )
    if for_update:
        statement = statement.with_for_update()
    return {row.token: row for row in session.connection().execute(statement)}


def get_participant_row_by_external_id(session: Session, *, external_id: str) -> Row | None:
    """The participant enrolled under this recruitment id (step columns and resume_hash)."""
    return (
        session.connection()
        .execute(_PARTICIPANT_BY_EXTERNAL_ID, {"external_id": external_id})
        .one_or_none()
    )


def set_participant_step(
    session: Session, *, participant_id: int, step_index: int, step_started_at: datetime
) -> None:
    """Move the participant to a step, which starts now (for its response time)."""
    session.connection().execute(
        _SET_STEP,
        {
            "participant_id": participant_id,
            "new_step": step_index,
            "new_step_started_at": step_started_at,
        },
    )


def set_last_seen(session: Session, *, token: str, at: datetime) -> None:
    """Record that the participant's page was seen (polled) at this time."""
    session.connection().execute(_SET_LAST_SEEN, {"participant_token": token, "seen_at": at})


def set_participant_status(
    session: Session, *, participant_id: int, status: str, completed_at: datetime
) -> None:
    """Set the participant's status and the time their participation ended."""
    session.connection().execute(
        _SET_STATUS,
        {"participant_id": participant_id, "new_status": status, "new_completed_at": completed_at},
    )


def get_trial(session: Session, *, participant_id: int, position: int) -> Row | None:
    """The participant's trial at this schedule position, or None."""
    return (
        session.connection()
        .execute(_TRIAL, {"participant_id": participant_id, "position": position})
        .one_or_none()
    )


def get_participant_step(session: Session, *, token: str) -> Row | None:
    """The step index, status and id of the participant with this token, or None."""
    return session.connection().execute(_STEP_OF, {"token": token}).one_or_none()


def get_trial_and_play(
    session: Session, *, participant_id: int, position: int, section: int
) -> Row:
    """The block and practice flag of the participant's trial at this position, and the play
    of this section (id, started_at, process; None when it has not been played)."""
    return (
        session.connection()
        .execute(
            _TRIAL_AND_PLAY,
            {"section": section, "participant_id": participant_id, "position": position},
        )
        .one()
    )


def _block_order_counts(session: Session, *conditions: Any) -> dict[tuple[str, ...], int]:
    order_text = cast(Participant.block_order, String)  # JSON has no equality on PostgreSQL
    rows = session.execute(select(order_text, func.count()).where(*conditions).group_by(order_text))
    counts: dict[tuple[str, ...], int] = {}
    for text, count in rows:
        key = tuple(json.loads(text))
        counts[key] = counts.get(key, 0) + int(count)
    return counts


def completed_block_orders(session: Session, *, kind: str) -> dict[tuple[str, ...], int]:
    """How many participants of this kind completed the study (not excluded), per block order."""
    return _block_order_counts(
        session,
        Participant.kind == kind,
        Participant.status == ParticipantStatus.COMPLETED,
        Participant.excluded_at.is_(None),  # excluded people do not count for balance
    )


def active_block_orders(
    session: Session, *, kind: str, seen_after: datetime
) -> dict[tuple[str, ...], int]:
    """How many participants of this kind are in progress (seen since then), per block order."""
    return _block_order_counts(
        session,
        Participant.kind == kind,
        Participant.status == ParticipantStatus.IN_PROGRESS,
        Participant.excluded_at.is_(None),
        func.coalesce(Participant.last_seen_at, Participant.step_started_at) >= seen_after,
    )


def taken_block_orders(
    session: Session, *, kind: str, seen_after: datetime
) -> dict[tuple[str, ...], int]:
    """Participants of this kind who hold a block order's slot, per order: completed, or in
    progress and seen since then (not excluded; a participant who stalls frees their slot)."""
    taken = completed_block_orders(session, kind=kind)
    for order, n in active_block_orders(session, kind=kind, seen_after=seen_after).items():
        taken[order] = taken.get(order, 0) + n
    return taken


def lock_enrolment(session: Session) -> None:
    """Enrolments one at a time until this transaction ends, so that two at once cannot both
    take the same block order's slot: PostgreSQL locks the control row (FOR UPDATE); SQLite's
    write transactions are one at a time already (and it renders no FOR UPDATE)."""
    session.execute(
        select(StudyControl.id).where(StudyControl.id == STUDY_CONTROL_ID).with_for_update()
    )


def count_toward_quota(session: Session, *, kind: str, seen_after: datetime) -> int:
    """Participants of this kind (not excluded) who completed or are in progress (seen since)."""
    completed = Participant.status == ParticipantStatus.COMPLETED
    running = (Participant.status == ParticipantStatus.IN_PROGRESS) & (
        func.coalesce(Participant.last_seen_at, Participant.step_started_at) >= seen_after
    )
    return int(
        session.scalar(
            select(func.count()).where(
                Participant.kind == kind,
                Participant.excluded_at.is_(None),
                completed | running,
            )
        )
        or 0
    )


def get_study_control(session: Session) -> StudyControl | None:
    """The study's control row (open/paused/closed, quota), or None if never set."""
    return session.get(StudyControl, STUDY_CONTROL_ID)


def ensure_link_key(session: Session, *, new_key: str) -> str:
    """The key that signs pilot and simulated links: the stored one, else `new_key` stored now
    (with an open study's control row if there is none yet). Safe when processes start at once."""
    row = session.get(StudyControl, STUDY_CONTROL_ID, with_for_update=True)
    if row is not None and row.link_key:
        return str(row.link_key)
    if row is None:
        try:
            with session.begin_nested():
                session.add(StudyControl(id=STUDY_CONTROL_ID, link_key=new_key))
            return new_key
        except IntegrityError:  # another process made the row first
            row = session.get(StudyControl, STUDY_CONTROL_ID, with_for_update=True)
            assert row is not None
            if row.link_key:
                return str(row.link_key)
    row.link_key = new_key
    return new_key


def get_play(session: Session, *, trial_id: int, section: int) -> Row | None:
    """The playback row of this trial's section, or None."""
    return (
        session.connection()
        .execute(_PLAY, {"trial_id": trial_id, "section": section})
        .one_or_none()
    )


def create_play(
    session: Session,
    *,
    trial_id: int,
    section: int,
    fractions: tuple[float, float, float, float],
    process: str | None = None,
) -> int:
    """Record that a section's playback was requested, with what it shows (start time, end
    time, start path, end path fractions of the motion) and the process that plays it;
    returns the play's id."""
    start_t, end_t, start_p, end_p = fractions
    result = session.connection().execute(
        _INSERT_PLAY,
        {
            "trial_id": trial_id,
            "section": section,
            "requested_at": utcnow(),
            "start_time_fraction": start_t,
            "end_time_fraction": end_t,
            "start_path_fraction": start_p,
            "end_path_fraction": end_p,
            "process": process,
        },
    )
    return _new_id(result)


def get_plays_by_id(session: Session, *, play_ids: Sequence[int]) -> dict[int, Row]:
    """Playback rows with their trial's position and participant id, by play id."""
    if not play_ids:
        return {}
    statement = _PLAY_BY_ID.where(SectionPlay.id.in_(sorted(set(play_ids))))
    return {row.id: row for row in session.connection().execute(statement)}


def set_plays_started(session: Session, *, started: Sequence[tuple[int, datetime]]) -> None:
    """Store when playbacks started (a viewer was attached): (play id, time) each."""
    if started:
        session.connection().execute(
            _SET_PLAY_STARTED, [{"play_id": play_id, "at": at} for play_id, at in started]
        )


def set_plays_ended(session: Session, *, ended: Sequence[tuple[int, datetime]]) -> None:
    """Store when playbacks ended: (play id, time) each."""
    if ended:
        session.connection().execute(
            _SET_PLAY_ENDED, [{"play_id": play_id, "at": at} for play_id, at in ended]
        )


def delete_plays(session: Session, *, play_ids: Sequence[int]) -> None:
    """Forget playbacks (aborted: the section is played again from its start)."""
    if play_ids:
        session.connection().execute(_DELETE_PLAY, [{"play_id": i} for i in play_ids])


def get_ranking(session: Session, *, trial_id: int, section: int) -> Row | None:
    """The stored ranking of this trial's section, or None."""
    return (
        session.connection()
        .execute(_RANKING, {"trial_id": trial_id, "section": section})
        .one_or_none()
    )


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
) -> None:
    """Store a ranking with its server timestamp and response time."""
    session.connection().execute(
        _INSERT_RANKING,
        {
            "trial_id": trial_id,
            "section": section,
            "ranking": ranking,
            "submitted_at": submitted_at,
            "response_time_ms": response_time_ms,
            "client_response_time_ms": client_response_time_ms,
            "idempotency_key": idempotency_key,
        },
    )


def get_answer(session: Session, *, participant_id: int, step_index: int) -> Row | None:
    """The stored answer of one step, or None."""
    return (
        session.connection()
        .execute(_ANSWER, {"participant_id": participant_id, "step_index": step_index})
        .one_or_none()
    )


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
) -> None:
    """Store the answer of a non-trial step."""
    session.connection().execute(
        _INSERT_ANSWER,
        {
            "participant_id": participant_id,
            "step_index": step_index,
            "kind": kind,
            "item": item,
            "value": value,
            "submitted_at": submitted_at,
            "response_time_ms": response_time_ms,
            "client_response_time_ms": client_response_time_ms,
            "idempotency_key": idempotency_key,
        },
    )


def add_event(
    session: Session, *, participant_id: int, kind: EventKind, detail: dict[str, Any] | None = None
) -> None:
    """Append one event to the participant's log."""
    add_events(session, events=[(participant_id, kind, detail or {})])


def add_events(
    session: Session, *, events: Sequence[tuple[int, EventKind, dict[str, Any]]]
) -> None:
    """Append several events at once: (participant id, kind, detail) each, all timed now."""
    if not events:
        return
    now = utcnow()
    session.connection().execute(
        _INSERT_EVENT,
        [
            {"participant_id": pid, "kind": kind, "detail": detail, "at": now}
            for pid, kind, detail in events
        ],
    )


def delete_unfinished_plays(session: Session, *, process: str | None = None) -> list[Row]:
    """Remove playbacks that never ended (server stopped mid-section) so they can be replayed:
    all of them, or (`process` given) those of that process and those of no process.

    Returns them (with their trial's position and participant id).
    """
    statement = _UNFINISHED_PLAYS
    if process is not None:
        statement = statement.where(
            or_(SectionPlay.process == process, SectionPlay.process.is_(None))
        )
    plays = list(session.connection().execute(statement).all())
    if plays:
        session.execute(delete(SectionPlay).where(SectionPlay.id.in_([p.id for p in plays])))
    return plays


def list_participants(
    session: Session,
    *,
    offset: int = 0,
    limit: int | None = None,
    tokens: Sequence[str] | None = None,
) -> list[Participant]:
    """Participants (all, or those with these tokens) with trials, rankings and plays, newest
    first (a page of them)."""
    query = (
        select(Participant)
        if tokens is None
        else select(Participant).where(Participant.token.in_(tokens))
    )
    return list(
        session.scalars(
            query.order_by(Participant.id.desc())
            .offset(offset)
            .limit(limit)
            .options(
                selectinload(Participant.trials).selectinload(Trial.rankings),
                selectinload(Participant.trials).selectinload(Trial.plays),
            )
        )
    )


def answers_of(session: Session, *, participant_ids: Sequence[int]) -> dict[int, list[Answer]]:
    """The answers of these participants in step order, by participant id."""
    out: dict[int, list[Answer]] = {pid: [] for pid in participant_ids}
    if not participant_ids:
        return out
    for answer in session.scalars(
        select(Answer)
        .where(Answer.participant_id.in_(participant_ids))
        .order_by(Answer.participant_id, Answer.step_index)
    ):
        out[answer.participant_id].append(answer)
    return out


def count_participants(session: Session) -> tuple[int, int]:
    """(enrolled, completed) participant counts."""
    enrolled = session.scalar(select(func.count(Participant.id))) or 0
    completed = (
        session.scalar(
            select(func.count(Participant.id)).where(
                Participant.status == ParticipantStatus.COMPLETED
            )
        )
        or 0
    )
    return enrolled, completed


def add_power_run(session: Session, *, result: dict[str, Any]) -> int:
    """Store a power simulation's result (``PowerResult.to_dict()``); returns its id."""
    row = PowerRun(
        study_hash=result["study_hash"],
        observer=result["observer"],
        seed=result["seed"],
        runs=result["runs"],
        result=result,
    )
    session.add(row)
    session.flush()
    return row.id


def power_runs(session: Session, *, limit: int = 50) -> list[PowerRun]:
    """The stored power simulations, newest first."""
    return list(session.scalars(select(PowerRun).order_by(PowerRun.id.desc()).limit(limit)))


def get_power_run(session: Session, *, run_id: int) -> PowerRun | None:
    """One stored power simulation, or None."""
    return session.get(PowerRun, run_id)


# -- dashboard sign-ins ----------------------------------------------------------------------


def add_dashboard_session(
    session: Session, *, key: str, created_at: datetime, expires_at: datetime
) -> None:
    """Record a sign-in (its id's hash); sign-ins expired by now are dropped on the way."""
    session.execute(delete(DashboardSession).where(DashboardSession.expires_at < created_at))
    session.add(DashboardSession(id=key, created_at=created_at, expires_at=expires_at))


def dashboard_session_live(session: Session, *, key: str, now: datetime) -> bool:
    """Whether this sign-in exists, has not expired and was not signed out."""
    return (
        session.scalar(
            select(func.count())
            .select_from(DashboardSession)
            .where(
                DashboardSession.id == key,
                DashboardSession.expires_at > now,
                DashboardSession.revoked_at.is_(None),
            )
        )
        == 1
    )


def revoke_dashboard_sessions(session: Session, *, now: datetime, key: str | None = None) -> int:
    """Sign out one sign-in (`key`), or every live one; how many were live."""
    statement = update(DashboardSession).where(
        DashboardSession.revoked_at.is_(None), DashboardSession.expires_at > now
    )
    if key is not None:
        statement = statement.where(DashboardSession.id == key)
    result = session.execute(statement.values(revoked_at=now))
    return int(result.rowcount)  # type: ignore[attr-defined]


def count_dashboard_sessions(session: Session, *, now: datetime) -> int:
    """Sign-ins that are live now."""
    return int(
        session.scalar(
            select(func.count())
            .select_from(DashboardSession)
            .where(DashboardSession.revoked_at.is_(None), DashboardSession.expires_at > now)
        )
        or 0
    )


# -- resuming on another device ----------------------------------------------------------------


def get_participant_by_resume_code(session: Session, *, code_hash: str) -> Row | None:
    """The participant whose resume link has this code's hash (with its expiry), or None."""
    return session.execute(
        select(Participant.id, Participant.token, Participant.resume_code_expires_at).where(
            Participant.resume_code_hash == code_hash
        )
    ).one_or_none()


def move_resume(session: Session, *, participant_id: int, resume_hash: str) -> None:
    """Bind resuming to another browser's secret; the resume link is used up."""
    session.execute(
        update(Participant)
        .where(Participant.id == participant_id)
        .values(resume_hash=resume_hash, resume_code_hash=None, resume_code_expires_at=None)
    )
