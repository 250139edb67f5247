"""Tables. The schema is created only by the Alembic migrations under migrations/."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    String,
    TypeDecorator,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

from app.vocabulary import ParticipantKind, ParticipantStatus, StudyState


def utcnow() -> datetime:
    """Timezone-aware now in UTC (all stored times are server times in UTC)."""
    return datetime.now(UTC)


class UTCDateTime(TypeDecorator[datetime]):
    """Timezone-aware UTC datetimes on every backend (SQLite forgets the zone on the way back)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is not None and value.tzinfo is None:
            raise ValueError("naive datetimes are not stored; use app.models.utcnow()")
        return value

    def process_result_value(self, value: datetime | None, dialect: Any) -> datetime | None:
        if value is not None and value.tzinfo is None:
            return value.replace(tzinfo=UTC)
        return value


class Base(DeclarativeBase):
    type_annotation_map = {datetime: UTCDateTime(), dict[str, Any]: JSON}


class Participant(Base):
    """One person taking the study, identified by an unguessable token."""

    __tablename__ = "participants"
    __table_args__ = (Index("ix_participants_kind_status", "kind", "status"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    token: Mapped[str] = mapped_column(String(64), unique=True, index=True)
    seed: Mapped[int] = mapped_column(Integer)
    study_hash: Mapped[str] = mapped_column(String(64))
    url_params: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)
    user_agent: Mapped[str | None] = mapped_column(String(512), default=None)
    step_index: Mapped[int] = mapped_column(Integer, default=0)
    created_at: Mapped[datetime] = mapped_column(default=utcnow, index=True)
    completed_at: Mapped[datetime | None] = mapped_column(default=None)
    # live, pilot or simulated: counterbalancing counts each kind apart.
    kind: Mapped[str] = mapped_column(String(16), default=ParticipantKind.LIVE)
    # PROLIFIC_PID or participant_label: one enrolment per external id (a second visit resumes).
    external_id: Mapped[str | None] = mapped_column(String(128), unique=True, default=None)
    block_order: Mapped[list[str]] = mapped_column(JSON, default=list)
    status: Mapped[str] = mapped_column(String(16), default=ParticipantStatus.IN_PROGRESS)
    step_started_at: Mapped[datetime] = mapped_column(default=utcnow)
    # The participant page's polls, persisted at most every HEARTBEAT_PERSIST_S.
    last_seen_at: Mapped[datetime | None] = mapped_column(default=utcnow, index=True)
    # Excluded people stay in the data, flagged, and out of the analysis and balance counts.
    excluded_at: Mapped[datetime | None] = mapped_column(default=None)
    exclusion_reason: Mapped[str | None] = mapped_column(String(500), default=None)
    # Hash of the enrolling browser's (or client's) resume secret: only it resumes by the
    # external id. A one-time resume link (its code's hash, until when) moves it elsewhere.
    resume_hash: Mapped[str | None] = mapped_column(String(64), default=None)
    resume_code_hash: Mapped[str | None] = mapped_column(
        String(64), unique=True, index=True, default=None
    )
    resume_code_expires_at: Mapped[datetime | None] = mapped_column(default=None)

    trials: Mapped[list[Trial]] = relationship(
        back_populates="participant", order_by="Trial.position", cascade="all, delete-orphan"
    )


class Trial(Base):
    """One scheduled (block, target, planner) motion of a participant, stored at enrolment."""

    __tablename__ = "trials"
    __table_args__ = (UniqueConstraint("participant_id", "position"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participants.id", ondelete="CASCADE"), index=True
    )
    position: Mapped[int] = mapped_column(Integer)
    block: Mapped[str] = mapped_column(String(64))  # the block (table layout) it belongs to
    target_id: Mapped[int] = mapped_column(Integer)
    planner: Mapped[str] = mapped_column(String(64))
    is_practice: Mapped[bool] = mapped_column(Boolean, default=False)

    participant: Mapped[Participant] = relationship(back_populates="trials")
    plays: Mapped[list[SectionPlay]] = relationship(
        back_populates="trial", order_by="SectionPlay.section", cascade="all, delete-orphan"
    )
    rankings: Mapped[list[Ranking]] = relationship(
        back_populates="trial", order_by="Ranking.section", cascade="all, delete-orphan"
    )


class SectionPlay(Base):
    """Playback of one section: requested, started once a viewer was attached, ended.

    What it showed, as fractions of the whole motion's duration and gripper path length: from
    ``start_*`` (the pause before it, or 0 when it replays from the home pose) to ``end_*`` (the
    section's end). Empty on plays stored before these were recorded.

    ``process`` names the server process that plays it (STUDY_PROCESS_NAME): when several
    serve one database, a restart clears only its own unfinished plays, and another process
    takes a play over when the participant was moved to it. Empty on plays stored before it
    was recorded.
    """

    __tablename__ = "section_plays"
    __table_args__ = (UniqueConstraint("trial_id", "section"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id", ondelete="CASCADE"), index=True)
    section: Mapped[int] = mapped_column(Integer)
    requested_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column(default=None)
    ended_at: Mapped[datetime | None] = mapped_column(default=None)
    start_time_fraction: Mapped[float | None] = mapped_column(Float, default=None)
    end_time_fraction: Mapped[float | None] = mapped_column(Float, default=None)
    start_path_fraction: Mapped[float | None] = mapped_column(Float, default=None)
    end_path_fraction: Mapped[float | None] = mapped_column(Float, default=None)
    process: Mapped[str | None] = mapped_column(String(64), default=None)

    trial: Mapped[Trial] = relationship(back_populates="plays")


class Ranking(Base):
    """The participant's ranking of the objects after a section (rank 1 first)."""

    __tablename__ = "rankings"
    __table_args__ = (UniqueConstraint("trial_id", "section"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id", ondelete="CASCADE"), index=True)
    section: Mapped[int] = mapped_column(Integer)
    ranking: Mapped[list[int]] = mapped_column(JSON)
    submitted_at: Mapped[datetime] = mapped_column(default=utcnow)
    response_time_ms: Mapped[int] = mapped_column(Integer)
    client_response_time_ms: Mapped[int | None] = mapped_column(Integer, default=None)
    idempotency_key: Mapped[str | None] = mapped_column(String(64), default=None)

    trial: Mapped[Trial] = relationship(back_populates="rankings")


class Answer(Base):
    """An answer to a non-trial step (consent, check, instructions, questions, demographics)."""

    __tablename__ = "answers"
    __table_args__ = (UniqueConstraint("participant_id", "step_index"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participants.id", ondelete="CASCADE"), index=True
    )
    step_index: Mapped[int] = mapped_column(Integer)
    kind: Mapped[str] = mapped_column(String(32))
    item: Mapped[str | None] = mapped_column(String(64), default=None)
    value: Mapped[dict[str, Any]] = mapped_column(JSON)
    submitted_at: Mapped[datetime] = mapped_column(default=utcnow)
    response_time_ms: Mapped[int] = mapped_column(Integer)
    client_response_time_ms: Mapped[int | None] = mapped_column(Integer, default=None)
    idempotency_key: Mapped[str | None] = mapped_column(String(64), default=None)


class Event(Base):
    """Timestamped log of what happened to a participant (playback, viewer, interruptions)."""

    __tablename__ = "events"
    __table_args__ = (Index("ix_events_participant_at", "participant_id", "at"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(
        ForeignKey("participants.id", ondelete="CASCADE"), index=True
    )
    at: Mapped[datetime] = mapped_column(default=utcnow)
    kind: Mapped[str] = mapped_column(String(64))
    detail: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)


class StudyControl(Base):
    """The study's one row of experimenter control: open/paused/closed and the live quota."""

    __tablename__ = "study_control"

    id: Mapped[int] = mapped_column(primary_key=True)
    state: Mapped[str] = mapped_column(String(16), default=StudyState.OPEN)
    quota: Mapped[int | None] = mapped_column(Integer, default=None)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow)
    # Key of the keyed hash that replaces external ids in exports (hex; made at the first one).
    export_key: Mapped[str | None] = mapped_column(String(128), default=None)
    # Key that signs pilot and simulated links (hex; made when the first one is asked for).
    link_key: Mapped[str | None] = mapped_column(String(128), default=None)


class DashboardSession(Base):
    """A dashboard sign-in: the session id's hash, until when, and whether it was ended."""

    __tablename__ = "admin_sessions"

    id: Mapped[str] = mapped_column(String(64), primary_key=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(index=True)
    revoked_at: Mapped[datetime | None] = mapped_column(default=None)


class AuditEntry(Base):
    """What an experimenter did (erasures, study control), without personal data."""

    __tablename__ = "audit_log"

    id: Mapped[int] = mapped_column(primary_key=True)
    at: Mapped[datetime] = mapped_column(default=utcnow)
    action: Mapped[str] = mapped_column(String(32))
    detail: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)


class PowerRun(Base):
    """A stored power simulation (app.simulate.power): what was asked and what came out."""

    __tablename__ = "power_runs"

    id: Mapped[int] = mapped_column(primary_key=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow, index=True)
    study_hash: Mapped[str] = mapped_column(String(64))
    observer: Mapped[str] = mapped_column(String(64))
    seed: Mapped[int] = mapped_column(Integer)
    runs: Mapped[int] = mapped_column(Integer)
    # PowerResult.to_dict(): sample sizes, observer parameters, tests, power per test and n.
    result: Mapped[dict[str, Any]] = mapped_column(JSON)
