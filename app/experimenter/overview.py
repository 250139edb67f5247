"""The study at a glance: the funnel per kind, block-order balance, durations, drop-outs.

Counts come from a few GROUP BY queries (quick with thousands of participants); a participant's
activity is their last heartbeat (the page's polls, see app/study/heartbeat.py) or step.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta

import numpy as np
from sqlalchemy import case, func, select
from sqlalchemy.orm import Session

from app import crud
from app.experimenter.progress import stage_words
from app.models import Participant
from app.study.assignment import block_orders
from app.study.definition import StudyDefinition
from app.study.flow import Step
from app.vocabulary import Activity, BlockOrderPolicy, ParticipantKind, ParticipantStatus


@dataclass(frozen=True)
class Funnel:
    """How far the participants of one kind (or all, kind "all") got.

    ``excluded`` participants are counted there only; the other counts leave them out.
    Active participants are ``online`` (seen within the online window), ``idle`` or ``stalled``
    (not seen for the stalled window).
    """

    kind: str
    enrolled: int = 0
    consented: int = 0
    declined: int = 0
    online: int = 0
    idle: int = 0
    stalled: int = 0
    completed: int = 0
    excluded: int = 0

    @property
    def in_progress(self) -> int:
        """Active participants (online, idle or stalled)."""
        return self.online + self.idle + self.stalled


@dataclass(frozen=True)
class OrderBalance:
    """Completed live participants (not excluded) with one block order."""

    order: tuple[str, ...]
    completed: int
    in_progress: int
    next_candidate: bool  # counterbalancing would give the next live participant this order


@dataclass(frozen=True)
class DropOut:
    """Participants who stopped (stalled, or declined at consent) at one stage of the study:
    a page, or a trial with its sections and rankings."""

    step_index: int  # the earliest step of the stage where someone stopped
    words: str
    stalled: int
    declined: int


@dataclass(frozen=True)
class Durations:
    """Time from enrolment to completion of completed live participants (not excluded)."""

    n: int
    median_s: float | None
    q1_s: float | None
    q3_s: float | None


@dataclass(frozen=True)
class Overview:
    funnels: tuple[Funnel, ...]  # "all" first, then each kind
    balance: tuple[OrderBalance, ...]
    block_order_policy: str
    durations: Durations
    dropouts: tuple[DropOut, ...]
    at: datetime


def activity_bucket(now: datetime, *, online_s: float, stalled_s: float):  # type: ignore[no-untyped-def]
    """SQL: "online", "idle" or "stalled" from the participant's last activity."""
    last = func.coalesce(Participant.last_seen_at, Participant.step_started_at)
    return case(
        (last >= now - timedelta(seconds=online_s), Activity.ONLINE),
        (last >= now - timedelta(seconds=stalled_s), Activity.IDLE),
        else_=Activity.STALLED,
    )


def funnels(
    session: Session, *, now: datetime, online_s: float, stalled_s: float
) -> tuple[Funnel, ...]:
    """The funnel of all participants, then of each kind (every kind listed, even if empty)."""
    bucket = activity_bucket(now, online_s=online_s, stalled_s=stalled_s)
    excluded = Participant.excluded_at.is_not(None)
    consented = Participant.step_index > 0
    rows = session.execute(
        select(
            Participant.kind, Participant.status, excluded, consented, bucket, func.count()
        ).group_by(Participant.kind, Participant.status, excluded, consented, bucket)
    ).all()
    kinds = [str(kind) for kind in ParticipantKind]
    kinds += sorted({str(row[0]) for row in rows} - set(kinds))
    counts: dict[str, dict[str, int]] = {k: dict.fromkeys(FUNNEL_FIELDS, 0) for k in kinds}
    for kind, status, is_excluded, has_consented, activity, n in rows:
        target = counts[str(kind)]
        target["enrolled"] += n
        if is_excluded:
            target["excluded"] += n
            continue
        if status == ParticipantStatus.DECLINED:
            target["declined"] += n
            continue
        if has_consented:
            target["consented"] += n
        if status == ParticipantStatus.COMPLETED:
            target["completed"] += n
        else:
            target[str(activity)] += n
    total = {field: sum(c[field] for c in counts.values()) for field in FUNNEL_FIELDS}
    return (Funnel("all", **total), *(Funnel(kind, **counts[kind]) for kind in kinds))


FUNNEL_FIELDS = (
    "enrolled", "consented", "declined", "online", "idle", "stalled", "completed", "excluded"
)  # fmt: skip


def balance(
    session: Session, *, definition: StudyDefinition, now: datetime, stalled_s: float
) -> tuple[OrderBalance, ...]:
    """Completed and in-progress live participants per block order, and the next one's order."""
    completed = crud.completed_block_orders(session, kind=ParticipantKind.LIVE)
    running = crud.active_block_orders(
        session, kind=ParticipantKind.LIVE, seen_after=now - timedelta(seconds=stalled_s)
    )
    orders = block_orders(definition)
    known = list(orders) + sorted((set(completed) | set(running)) - set(orders))
    if definition.block_order == BlockOrderPolicy.COUNTERBALANCED:  # as enrolment counts
        taken = {order: completed.get(order, 0) + running.get(order, 0) for order in orders}
        least = min(taken.values())
        candidates = {order for order in orders if taken[order] == least}
    elif definition.block_order == BlockOrderPolicy.FIXED:
        candidates = {tuple(block.name for block in definition.blocks)}
    else:
        candidates = set()  # random: any order
    return tuple(
        OrderBalance(
            order=order,
            completed=completed.get(order, 0),
            in_progress=running.get(order, 0),
            next_candidate=order in candidates,
        )
        for order in known
    )


def durations(session: Session) -> Durations:
    """Median and quartiles of completion times of completed live participants."""
    rows = session.execute(
        select(Participant.created_at, Participant.completed_at).where(
            Participant.kind == ParticipantKind.LIVE,
            Participant.status == ParticipantStatus.COMPLETED,
            Participant.excluded_at.is_(None),
        )
    ).all()
    seconds = np.array(
        [(done - start).total_seconds() for start, done in rows if done is not None], dtype=float
    )
    if seconds.size == 0:
        return Durations(n=0, median_s=None, q1_s=None, q3_s=None)
    q1, median, q3 = np.percentile(seconds, [25, 50, 75])
    return Durations(n=int(seconds.size), median_s=float(median), q1_s=float(q1), q3_s=float(q3))


def dropouts(
    session: Session,
    *,
    steps: Sequence[Step],
    n_practice: int,
    n_trials: int,
    now: datetime,
    stalled_s: float,
) -> tuple[DropOut, ...]:
    """Per stage, the live participants (not excluded) who stalled there or declined there."""
    last = func.coalesce(Participant.last_seen_at, Participant.step_started_at)
    stalled = (Participant.status == ParticipantStatus.IN_PROGRESS) & (
        last < now - timedelta(seconds=stalled_s)
    )
    declined = Participant.status == ParticipantStatus.DECLINED
    rows = session.execute(
        select(Participant.step_index, stalled, func.count())
        .where(
            Participant.kind == ParticipantKind.LIVE,
            Participant.excluded_at.is_(None),
            stalled | declined,
        )
        .group_by(Participant.step_index, stalled)
    ).all()
    by_stage: dict[str, list[int]] = {}  # stage -> [first step, stalled, declined]
    for step_index, is_stalled, n in sorted(rows, key=lambda row: int(row[0])):
        index = min(int(step_index), len(steps) - 1)
        stage = stage_words(steps[index], n_practice=n_practice, n_trials=n_trials)
        entry = by_stage.setdefault(stage, [index, 0, 0])
        entry[1 if is_stalled else 2] += n
    return tuple(
        DropOut(step_index=first, words=words, stalled=stalled, declined=declined)
        for words, (first, stalled, declined) in sorted(by_stage.items(), key=lambda kv: kv[1][0])
    )


def study_overview(
    session: Session,
    *,
    definition: StudyDefinition,
    steps: Sequence[Step],
    n_practice: int,
    n_trials: int,
    now: datetime,
    online_s: float,
    stalled_s: float,
) -> Overview:
    """Everything the overview page shows, read in one transaction."""
    return Overview(
        funnels=funnels(session, now=now, online_s=online_s, stalled_s=stalled_s),
        balance=balance(session, definition=definition, now=now, stalled_s=stalled_s),
        block_order_policy=definition.block_order,
        durations=durations(session),
        dropouts=dropouts(
            session,
            steps=steps,
            n_practice=n_practice,
            n_trials=n_trials,
            now=now,
            stalled_s=stalled_s,
        ),
        at=now,
    )
