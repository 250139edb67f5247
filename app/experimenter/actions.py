"""What an experimenter does: exclude and include, hand out a resume link, erase a person's
data, control enrolment.

Each function runs inside the caller's write transaction and logs what it did: exclusions as
the participant's events; erasures and study control in the audit log, without personal data
(an erased participant's events go with them).
"""

from __future__ import annotations

import secrets
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from app import crud
from app.experimenter.pseudonym import key_of_pseudonym
from app.models import (
    Answer,
    AuditEntry,
    Event,
    Participant,
    Ranking,
    SectionPlay,
    StudyControl,
    Trial,
    utcnow,
)
from app.study import enrolment
from app.vocabulary import EventKind, ParticipantKind, ParticipantStatus, StudyState

MAX_REASON_LENGTH = 500
RESUME_CODE_BYTES = 24
AUDIT_SHOWN = 200


class ActionRefused(ValueError):
    """An experimenter's action that cannot be done as asked (the message says why)."""


class ParticipantNotFound(ActionRefused):
    """No participant has the token (or external id) the action names."""


@dataclass(frozen=True)
class Control:
    """Whether the study enrols, and the live quota (None: no quota)."""

    state: str
    quota: int | None
    updated_at: datetime | None


@dataclass(frozen=True)
class Erasure:
    """What an erasure removed (row counts per table)."""

    rows: dict[str, int]


def _participant(session: Session, token: str) -> Participant:
    participant = session.scalars(
        select(Participant).where(Participant.token == token).with_for_update()
    ).one_or_none()
    if participant is None:
        raise ParticipantNotFound("no participant has this token")
    return participant


def _reason(reason: str) -> str:
    reason = reason.strip()
    if not reason:
        raise ActionRefused("give a reason (it is kept with the participant's data)")
    if len(reason) > MAX_REASON_LENGTH:
        raise ActionRefused(f"the reason must be at most {MAX_REASON_LENGTH} characters")
    return reason


def exclude(session: Session, *, token: str, reason: str, at: datetime | None = None) -> None:
    """Flag the participant as excluded (kept in the data, out of analysis and balance)."""
    reason = _reason(reason)
    participant = _participant(session, token)
    if participant.excluded_at is not None:
        raise ActionRefused("this participant is already excluded")
    at = at or utcnow()
    participant.excluded_at = at
    participant.exclusion_reason = reason
    session.add(
        Event(
            participant_id=participant.id,
            at=at,
            kind=EventKind.EXCLUDED,
            detail={"reason": reason},
        )
    )


def make_resume_link(session: Session, *, token: str, at: datetime | None = None) -> str:
    """A one-time code that moves the participant's resuming to another browser (they changed
    device); it works for RESUME_LINK_HOURS and replaces any earlier one. Logged in their
    events; only its hash is stored."""
    participant = _participant(session, token)
    at = at or utcnow()
    if participant.status != ParticipantStatus.IN_PROGRESS:
        raise ActionRefused(f"this participant has {participant.status}: nothing to continue")
    code = secrets.token_urlsafe(RESUME_CODE_BYTES)
    expires = at + timedelta(hours=enrolment.RESUME_LINK_HOURS)
    participant.resume_code_hash = enrolment.resume_hash(code)
    participant.resume_code_expires_at = expires
    session.add(
        Event(
            participant_id=participant.id,
            at=at,
            kind=EventKind.RESUME_LINK_MADE,
            detail={"expires_at": expires.isoformat()},
        )
    )
    return code


def include(session: Session, *, token: str, reason: str, at: datetime | None = None) -> None:
    """Undo an exclusion (the exclusion stays in the participant's events)."""
    reason = _reason(reason)
    participant = _participant(session, token)
    if participant.excluded_at is None:
        raise ActionRefused("this participant is not excluded")
    at = at or utcnow()
    participant.excluded_at = None
    participant.exclusion_reason = None
    session.add(
        Event(
            participant_id=participant.id,
            at=at,
            kind=EventKind.INCLUDED,
            detail={"reason": reason},
        )
    )


def find_token(session: Session, *, token_or_external_id: str) -> str:
    """The token of the participant with this token, participant id (the exports' P00021)
    or external (recruitment) id."""
    key = token_or_external_id.strip()
    if not key:
        raise ActionRefused("give the participant's token, participant id or external id")
    # External ids are stored as "PARAMETER:value" (e.g. "PROLIFIC_PID:5f3c..."); either works.
    escaped = key.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")
    by_key = key_of_pseudonym(key)  # also an external id: refused below, as ambiguous
    tokens = list(
        session.scalars(
            select(Participant.token).where(
                (Participant.token == key)
                | (Participant.external_id == key)
                | Participant.external_id.like(f"%:{escaped}", escape="\\")
                | (Participant.id == (by_key if by_key is not None else -1))
            )
        )
    )
    if not tokens:
        raise ParticipantNotFound("no participant has this token, participant id or external id")
    if len(tokens) > 1:
        raise ActionRefused(
            "several participants have this id (under different link parameters, or as a "
            "participant id and an external id); give it with its parameter name (e.g. "
            "PROLIFIC_PID:...) or the token"
        )
    return str(tokens[0])


ERASE_CHUNK = 5000  # participants per DELETE statement (SQLite binds at most 32766 values)
ERASED_SIMULATED = "erased_simulated"  # the audit log's action of the bulk deletion
ERASED_TABLES = ("rankings", "section_plays", "trials", "answers", "events", "participants")


def _delete_rows(session: Session, *, participant_ids: Sequence[int]) -> dict[str, int]:
    """Delete every row of these participants; row counts per table."""
    rows = dict.fromkeys(ERASED_TABLES, 0)
    for first in range(0, len(participant_ids), ERASE_CHUNK):
        ids = list(participant_ids[first : first + ERASE_CHUNK])
        trial_ids = select(Trial.id).where(Trial.participant_id.in_(ids))
        # Children first, explicitly: SQLite enforces ON DELETE CASCADE only with foreign keys on.
        for name, statement in (
            ("rankings", delete(Ranking).where(Ranking.trial_id.in_(trial_ids))),
            ("section_plays", delete(SectionPlay).where(SectionPlay.trial_id.in_(trial_ids))),
            ("trials", delete(Trial).where(Trial.participant_id.in_(ids))),
            ("answers", delete(Answer).where(Answer.participant_id.in_(ids))),
            ("events", delete(Event).where(Event.participant_id.in_(ids))),
            ("participants", delete(Participant).where(Participant.id.in_(ids))),
        ):
            result = session.execute(statement, execution_options={"synchronize_session": False})
            rows[name] += int(result.rowcount)  # type: ignore[attr-defined]
    return rows


def erase(session: Session, *, token: str, at: datetime | None = None) -> Erasure:
    """Delete every row of the participant (GDPR erasure); the audit log keeps only counts."""
    participant = _participant(session, token)
    rows = _delete_rows(session, participant_ids=[participant.id])
    session.add(
        AuditEntry(
            at=at or utcnow(),
            action="erased",
            detail={"kind": participant.kind, "status": participant.status, "rows": rows},
        )
    )
    return Erasure(rows=rows)


def erase_simulated(session: Session, *, at: datetime | None = None) -> Erasure:
    """Delete every simulated participant with all their rows; one audit entry with the counts.

    `rows["participants"]` is how many were deleted; nothing to delete logs nothing.
    """
    ids = list(
        session.scalars(  # locked first (PostgreSQL): their own requests wait, then find nothing
            select(Participant.id)
            .where(Participant.kind == ParticipantKind.SIMULATED)
            .order_by(Participant.id)
            .with_for_update()
        )
    )
    rows = _delete_rows(session, participant_ids=ids)
    if ids:
        session.add(AuditEntry(at=at or utcnow(), action=ERASED_SIMULATED, detail={"rows": rows}))
    return Erasure(rows=rows)


def count_simulated(session: Session) -> int:
    """How many simulated participants there are."""
    return int(
        session.scalar(select(func.count()).where(Participant.kind == ParticipantKind.SIMULATED))
        or 0
    )


def completer_external_ids(session: Session, *, include_excluded: bool = False) -> list[str]:
    """External ids of completed live participants, oldest completion first (for approval)."""
    conditions = [
        Participant.kind == ParticipantKind.LIVE,
        Participant.status == ParticipantStatus.COMPLETED,
        Participant.external_id.is_not(None),
    ]
    if not include_excluded:
        conditions.append(Participant.excluded_at.is_(None))
    return [
        str(value).split(":", 1)[-1]  # the platform's id without the link parameter's name
        for value in session.scalars(
            select(Participant.external_id).where(*conditions).order_by(Participant.completed_at)
        )
    ]


def get_control(session: Session) -> Control:
    """The study's control row (open and without quota until an experimenter sets one)."""
    row = crud.get_study_control(session)
    if row is None:
        return Control(state=StudyState.OPEN, quota=None, updated_at=None)
    return Control(state=row.state, quota=row.quota, updated_at=row.updated_at)


def set_control(
    session: Session, *, state: str, quota: int | None, at: datetime | None = None
) -> Control:
    """Open, pause or close the study and set the live quota; logged in the audit log."""
    if state not in tuple(StudyState):
        raise ActionRefused(f"state must be one of {', '.join(StudyState)}")
    if quota is not None and (isinstance(quota, bool) or not 1 <= quota <= 1_000_000):
        raise ActionRefused("the quota must be a whole number from 1 to 1000000, or empty")
    at = at or utcnow()
    row = session.get(StudyControl, crud.STUDY_CONTROL_ID, with_for_update=True)
    before: dict[str, Any] = {"state": StudyState.OPEN.value, "quota": None}
    if row is None:
        row = StudyControl(id=crud.STUDY_CONTROL_ID)
        session.add(row)
    else:
        before = {"state": row.state, "quota": row.quota}
    row.state, row.quota, row.updated_at = state, quota, at
    session.add(
        AuditEntry(
            at=at,
            action="study_control",
            detail={"before": before, "after": {"state": str(state), "quota": quota}},
        )
    )
    return Control(state=state, quota=quota, updated_at=at)


def audit_log(session: Session, *, limit: int = AUDIT_SHOWN) -> list[AuditEntry]:
    """The newest audit entries first."""
    return list(session.scalars(select(AuditEntry).order_by(AuditEntry.id.desc()).limit(limit)))
