"""One participant as the experimenter sees them: schedule, plays, rankings in labels, answers,
the browser check and the event timeline."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session, selectinload

from app.experimenter.progress import progress_words
from app.experimenter.pseudonym import pseudonym_of
from app.models import Answer, Event, Participant, Trial
from app.study.definition import QuestionDef
from app.study.runtime import StudyRuntime
from app.vocabulary import EventKind, StepKind
from planners import Layout

EVENTS_SHOWN = 500  # the newest; the page says how many there are in all


@dataclass(frozen=True)
class RankedObject:
    rank: int
    object_id: int
    label: str
    name: str
    is_target: bool


@dataclass(frozen=True)
class RankingRecord:
    section: int
    objects: tuple[RankedObject, ...]
    target_rank: int | None  # None when the target was not ranked
    submitted_at: datetime
    response_ms: int

    @property
    def correct(self) -> bool:
        return self.target_rank == 1


@dataclass(frozen=True)
class PlayRecord:
    section: int
    requested_at: datetime
    started_at: datetime | None
    ended_at: datetime | None


@dataclass(frozen=True)
class TrialRecord:
    position: int
    number: str  # "practice" or "12 of 30"
    is_practice: bool
    block: str
    layout: str
    target_id: int
    target_label: str
    target_name: str
    planner: str
    plays: tuple[PlayRecord, ...]
    rankings: tuple[RankingRecord, ...]


@dataclass(frozen=True)
class AnswerRecord:
    step_index: int
    kind: str
    items: tuple[tuple[str, str, Any], ...]  # (question id, prompt, answer)
    submitted_at: datetime
    response_ms: int


@dataclass(frozen=True)
class EventRecord:
    at: datetime
    kind: str
    detail: dict[str, Any]

    @property
    def clicked_label(self) -> str | None:
        """The label of the object an object_clicked event names (None: another kind)."""
        if self.kind != EventKind.OBJECT_CLICKED or not isinstance(self.detail, dict):
            return None
        label = self.detail.get("label")
        return str(label) if label else None


@dataclass(frozen=True)
class ParticipantDetail:
    id: int
    token: str
    kind: str
    status: str
    progress: str
    external_id: str | None
    url_params: dict[str, Any]
    user_agent: str | None
    seed: int
    study_hash: str
    same_study: bool  # enrolled under the definition the server runs now
    block_order: tuple[str, ...]
    started: datetime
    completed: datetime | None
    last_seen: datetime | None
    excluded_at: datetime | None
    exclusion_reason: str | None
    check: Mapping[str, Any] | None  # the browser check's answer: webgl, width, height, software_gl
    answers: tuple[AnswerRecord, ...]
    trials: tuple[TrialRecord, ...]
    events: tuple[EventRecord, ...]  # newest first, at most EVENTS_SHOWN
    events_total: int
    camera_events: int

    @property
    def pseudonym(self) -> str:
        """The id the exports know them by, e.g. "P00021"."""
        return pseudonym_of(self.id)


def ranked_objects(layout: Layout, ranking: list[int], target_id: int) -> tuple[RankedObject, ...]:
    """A stored ranking (object ids, rank 1 first) with the layout's labels and names."""
    by_id = {obj.id: obj for obj in layout.objects}
    out = []
    for rank, object_id in enumerate(ranking, start=1):
        obj = by_id.get(object_id)
        out.append(
            RankedObject(
                rank=rank,
                object_id=object_id,
                label=obj.label if obj else f"#{object_id}",
                name=obj.name if obj else "unknown object",
                is_target=object_id == target_id,
            )
        )
    return tuple(out)


def _answer_items(runtime: StudyRuntime, answer: Answer) -> tuple[tuple[str, str, Any], ...]:
    if answer.kind in (StepKind.QUESTION, StepKind.DEMOGRAPHICS):
        items = []
        for item_id, value in answer.value.items():
            try:
                question: QuestionDef | None = runtime.definition.question(item_id)
            except KeyError:
                question = None
            items.append((item_id, question.prompt if question else item_id, value))
        return tuple(items)
    return tuple((key, key, value) for key, value in answer.value.items())


def participant_detail(
    session: Session,
    *,
    runtime: StudyRuntime,
    token: str,
    show_camera_events: bool = False,
) -> ParticipantDetail | None:
    """Everything about the participant with this token, or None."""
    participant = session.scalars(
        select(Participant)
        .where(Participant.token == token)
        .options(
            selectinload(Participant.trials).selectinload(Trial.rankings),
            selectinload(Participant.trials).selectinload(Trial.plays),
        )
    ).one_or_none()
    if participant is None:
        return None
    answers = list(
        session.scalars(
            select(Answer)
            .where(Answer.participant_id == participant.id)
            .order_by(Answer.step_index)
        )
    )
    event_filter = [Event.participant_id == participant.id]
    camera_events = (
        session.scalar(
            select(func.count()).where(*event_filter, Event.kind == EventKind.CAMERA_CHANGED)
        )
        or 0
    )
    events_total = session.scalar(select(func.count()).where(*event_filter)) or 0
    if not show_camera_events:
        event_filter.append(Event.kind != EventKind.CAMERA_CHANGED)
    events = session.scalars(
        select(Event)
        .where(*event_filter)
        .order_by(Event.at.desc(), Event.id.desc())
        .limit(EVENTS_SHOWN)
    )
    pages = runtime.pages
    check = next((a.value for a in answers if a.kind == StepKind.CHECK), None)
    return ParticipantDetail(
        id=participant.id,
        token=participant.token,
        kind=participant.kind,
        status=participant.status,
        progress=progress_words(
            runtime.steps,
            participant.step_index,
            participant.status,
            n_practice=pages.n_practice,
            n_trials=pages.n_trials,
        ),
        external_id=participant.external_id,
        url_params=dict(participant.url_params or {}),
        user_agent=participant.user_agent,
        seed=participant.seed,
        study_hash=participant.study_hash,
        same_study=participant.study_hash == runtime.definition.hash,
        block_order=tuple(participant.block_order),
        started=participant.created_at,
        completed=participant.completed_at,
        last_seen=participant.last_seen_at,
        excluded_at=participant.excluded_at,
        exclusion_reason=participant.exclusion_reason,
        check=check,
        answers=tuple(
            AnswerRecord(
                step_index=a.step_index,
                kind=a.kind,
                items=_answer_items(runtime, a),
                submitted_at=a.submitted_at,
                response_ms=a.response_time_ms,
            )
            for a in answers
            if a.kind != StepKind.CHECK
        ),
        trials=tuple(_trial_record(runtime, trial) for trial in participant.trials),
        events=tuple(EventRecord(at=e.at, kind=e.kind, detail=e.detail) for e in events),
        events_total=int(events_total),
        camera_events=int(camera_events),
    )


def _trial_record(runtime: StudyRuntime, trial: Trial) -> TrialRecord:
    layout = runtime.layouts.get(trial.block)
    target = next((o for o in layout.objects if o.id == trial.target_id), None) if layout else None
    n_practice = runtime.pages.n_practice
    rankings = []
    for ranking in trial.rankings:
        objects = ranked_objects(layout, list(ranking.ranking), trial.target_id) if layout else ()
        target_rank = next((o.rank for o in objects if o.is_target), None)
        rankings.append(
            RankingRecord(
                section=ranking.section,
                objects=objects,
                target_rank=target_rank,
                submitted_at=ranking.submitted_at,
                response_ms=ranking.response_time_ms,
            )
        )
    return TrialRecord(
        position=trial.position,
        number="practice"
        if trial.is_practice
        else f"{trial.position - n_practice + 1} of {runtime.pages.n_trials}",
        is_practice=trial.is_practice,
        block=trial.block,
        layout=layout.name if layout else "(not in this study definition)",
        target_id=trial.target_id,
        target_label=target.label if target else f"#{trial.target_id}",
        target_name=target.name if target else "",
        planner=trial.planner,
        plays=tuple(
            PlayRecord(
                section=play.section,
                requested_at=play.requested_at,
                started_at=play.started_at,
                ended_at=play.ended_at,
            )
            for play in trial.plays
        ),
        rankings=tuple(rankings),
    )
