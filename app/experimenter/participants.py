"""The participants table: one page of filtered, sorted participants, read with one query."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from datetime import UTC, datetime, timedelta
from typing import Any

from sqlalchemy import ColumnElement, func, or_, select
from sqlalchemy.orm import Session

from app.experimenter.overview import activity_bucket
from app.experimenter.progress import progress_words
from app.experimenter.pseudonym import key_of_pseudonym, pseudonym_of
from app.models import Participant
from app.study.flow import Step
from app.vocabulary import STATUS_ALIASES, Activity, ParticipantKind, ParticipantStatus

PER_PAGE_CHOICES = (25, 50, 100, 250, 500)  # the page sizes the list offers
PER_PAGE_DEFAULT = 50
PER_PAGE_MAX = max(PER_PAGE_CHOICES)
MAX_SEARCH_LENGTH = 128
SORT_KEYS = ("started", "last_seen", "status", "kind", "step", "duration", "external_id")
ACTIVITIES = tuple(Activity)  # of participants in progress, by their last poll


@dataclass(frozen=True)
class ParticipantQuery:
    """Filters, sort and page of the participants table (all optional; checked on creation)."""

    status: str | None = None
    kind: str | None = None
    excluded: bool | None = None
    activity: str | None = None  # one of ACTIVITIES (participants in progress only)
    search: str | None = None  # a participant id (P00021), part of the external id, or the
    # start of the token
    started_from: datetime | None = None
    started_to: datetime | None = None
    sort: str = "started"
    descending: bool = True
    page: int = 1
    per_page: int = PER_PAGE_DEFAULT

    def __post_init__(self) -> None:
        if self.status is not None:  # the older words too ("active")
            object.__setattr__(self, "status", STATUS_ALIASES.get(self.status, self.status))
        if self.status is not None and self.status not in tuple(ParticipantStatus):
            raise ValueError(f"status must be one of {', '.join(ParticipantStatus)}")
        if self.kind is not None and self.kind not in tuple(ParticipantKind):
            raise ValueError(f"kind must be one of {', '.join(ParticipantKind)}")
        if self.activity is not None and self.activity not in ACTIVITIES:
            raise ValueError(f"activity must be one of {', '.join(ACTIVITIES)}")
        if self.sort not in SORT_KEYS:
            raise ValueError(f"sort must be one of {', '.join(SORT_KEYS)}")
        if self.page < 1:
            raise ValueError(f"page must be at least 1, got {self.page}")
        if self.per_page not in PER_PAGE_CHOICES:
            raise ValueError(f"per_page must be one of {', '.join(map(str, PER_PAGE_CHOICES))}")
        if self.search is not None and len(self.search) > MAX_SEARCH_LENGTH:
            raise ValueError(f"search must be at most {MAX_SEARCH_LENGTH} characters")
        if self.started_from and self.started_to and self.started_from > self.started_to:
            raise ValueError("started_from must not be after started_to")


@dataclass(frozen=True)
class ParticipantRow:
    """One line of the participants table."""

    id: int
    token: str
    kind: str
    status: str
    external_id: str | None
    started: datetime
    last_seen: datetime | None
    completed: datetime | None
    step_index: int
    progress: str  # e.g. "motion 12 of 30 · section 2"
    duration_s: float | None  # to completion, or so far for people in progress
    excluded: bool
    exclusion_reason: str | None
    online: bool
    stalled: bool

    @property
    def pseudonym(self) -> str:
        """The id the exports know them by, e.g. "P00021"."""
        return pseudonym_of(self.id)

    @property
    def flags(self) -> tuple[str, ...]:
        """Short tags: the kind unless live, excluded, online, stalled."""
        tags = [] if self.kind == ParticipantKind.LIVE else [self.kind]
        if self.excluded:
            tags.append("excluded")
        if self.online:
            tags.append("online")
        if self.stalled:
            tags.append("stalled")
        return tuple(tags)


@dataclass(frozen=True)
class ParticipantPage:
    rows: tuple[ParticipantRow, ...]
    total: int  # matching the filters
    query: ParticipantQuery

    @property
    def pages(self) -> int:
        return max(1, -(-self.total // self.query.per_page))


def _duration_seconds(session: Session, end: Any, start: Any) -> ColumnElement[Any]:
    """SQL seconds between two timestamps on this backend."""
    if session.get_bind().dialect.name == "sqlite":
        return (func.julianday(end) - func.julianday(start)) * 86400.0
    return func.extract("epoch", end - start)


def _conditions(
    query: ParticipantQuery, *, now: datetime, online_s: float, stalled_s: float
) -> list[ColumnElement[bool]]:
    conditions: list[ColumnElement[bool]] = []
    if query.activity is not None:
        bucket = activity_bucket(now, online_s=online_s, stalled_s=stalled_s)
        conditions.append(Participant.status == ParticipantStatus.IN_PROGRESS)
        conditions.append(bucket == query.activity)
    if query.status is not None:
        conditions.append(Participant.status == query.status)
    if query.kind is not None:
        conditions.append(Participant.kind == query.kind)
    if query.excluded is not None:
        excluded = Participant.excluded_at.is_not(None)
        conditions.append(excluded if query.excluded else ~excluded)
    if query.search:
        text = query.search.strip()
        escaped = text.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")
        number = key_of_pseudonym(text)
        conditions.append(
            or_(
                Participant.external_id.ilike(f"%{escaped}%", escape="\\"),
                Participant.token.like(f"{escaped}%", escape="\\"),
                *([Participant.id == number] if number is not None else []),
            )
        )
    if query.started_from is not None:
        conditions.append(Participant.created_at >= query.started_from)
    if query.started_to is not None:
        conditions.append(Participant.created_at <= query.started_to)
    return conditions


def participants_page(
    session: Session,
    query: ParticipantQuery,
    *,
    steps: Sequence[Step],
    n_practice: int,
    n_trials: int,
    now: datetime,
    online_s: float,
    stalled_s: float,
) -> ParticipantPage:
    """One page of participants matching the query, and how many match in all. A page past
    the last one is the last one (a link kept from before an erasure, say)."""
    conditions = _conditions(query, now=now, online_s=online_s, stalled_s=stalled_s)
    total = session.scalar(select(func.count()).select_from(Participant).where(*conditions)) or 0
    last_page = max(1, -(-int(total) // query.per_page))
    if query.page > last_page:
        query = replace(query, page=last_page)
    last_seen = func.coalesce(Participant.last_seen_at, Participant.step_started_at)
    end = func.coalesce(Participant.completed_at, last_seen)
    duration = _duration_seconds(session, end, Participant.created_at)
    sort_column: Any = {
        "started": Participant.created_at,
        "last_seen": last_seen,
        "status": Participant.status,
        "kind": Participant.kind,
        "step": Participant.step_index,
        "duration": duration,
        "external_id": Participant.external_id,
    }[query.sort]
    order = sort_column.desc() if query.descending else sort_column.asc()
    tie = Participant.id.desc() if query.descending else Participant.id.asc()
    rows = session.execute(
        select(
            Participant.id,
            Participant.token,
            Participant.kind,
            Participant.status,
            Participant.external_id,
            Participant.created_at,
            last_seen.label("last_seen"),
            Participant.completed_at,
            Participant.step_index,
            duration.label("duration"),
            Participant.excluded_at,
            Participant.exclusion_reason,
        )
        .where(*conditions)
        .order_by(order, tie)
        .offset((query.page - 1) * query.per_page)
        .limit(query.per_page)
    ).all()
    online_after = now - timedelta(seconds=online_s)
    stalled_before = now - timedelta(seconds=stalled_s)
    return ParticipantPage(
        rows=tuple(
            _row(row, steps, n_practice, n_trials, online_after, stalled_before) for row in rows
        ),
        total=int(total),
        query=query,
    )


def _aware(value: Any) -> datetime | None:
    """A timestamp read through an SQL expression (SQLite gives text or naive values)."""
    if value is None:
        return None
    if isinstance(value, str):
        value = datetime.fromisoformat(value)
    if value.tzinfo is None:
        value = value.replace(tzinfo=UTC)
    return value


def _row(
    row: Any,
    steps: Sequence[Step],
    n_practice: int,
    n_trials: int,
    online_after: datetime,
    stalled_before: datetime,
) -> ParticipantRow:
    last_seen = _aware(row.last_seen)
    active = row.status == ParticipantStatus.IN_PROGRESS
    return ParticipantRow(
        id=row.id,
        token=row.token,
        kind=row.kind,
        status=row.status,
        external_id=row.external_id,
        started=row.created_at,
        last_seen=last_seen,
        completed=row.completed_at,
        step_index=row.step_index,
        progress=progress_words(
            steps, row.step_index, row.status, n_practice=n_practice, n_trials=n_trials
        ),
        duration_s=None if row.duration is None else float(row.duration),
        excluded=row.excluded_at is not None,
        exclusion_reason=row.exclusion_reason,
        online=active and last_seen is not None and last_seen >= online_after,
        stalled=active and last_seen is not None and last_seen < stalled_before,
    )
