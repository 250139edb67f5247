"""The study's data as export rows: responses (one per ranking), participants, events.

Participants are read a batch at a time (ids ascending), so a study of any size is exported in
bounded memory. Rows are plain dicts keyed by the names in app/experimenter/columns.py; values
are Python values (times as aware datetimes); the writers format them.
"""

from __future__ import annotations

import hashlib
import hmac
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from functools import cached_property
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from app.experimenter.columns import PARTICIPANT_COLUMNS, response_columns
from app.experimenter.preview import STUDY_XI_VARIANT
from app.experimenter.pseudonym import pseudonym_of
from app.experimenter.scores import balanced_distance_table, score_with_table
from app.models import Answer, Event, Participant, Ranking, SectionPlay, Trial
from app.study.definition import DECLINED_SUFFIX, PREFER_NOT_TO_SAY
from app.study.enrolment import EXTERNAL_ID_PARAMS
from app.study.runtime import StudyRuntime
from app.vocabulary import ParticipantKind, StepKind
from planners import clutteredness

BATCH = 200  # participants read at a time
EXTERNAL_ID_HASH_CHARS = 16


def keyed_hash(key: bytes, value: str) -> str:
    """An external id replaced by HMAC-SHA256 under the study's export key (hex, shortened)."""
    return hmac.new(key, value.encode("utf-8"), hashlib.sha256).hexdigest()[:EXTERNAL_ID_HASH_CHARS]


@dataclass(frozen=True)
class MotionFacts:
    """Per (block, target, planner): what a play of each section shows, as fractions of the
    motion's time and path length (start time, end time, start path, end path); for plays
    stored before plays recorded it themselves."""

    play_fractions: dict[int, tuple[float, float, float, float]]


class StudyFacts:
    """What every row needs from the running study: layouts, xi, section ends, questions."""

    def __init__(
        self, runtime: StudyRuntime, *, required_external_param: str | None = None
    ) -> None:
        self.runtime = runtime
        # Link parameters holding a person's platform id: hashed unless exported as they are.
        self.private_params = frozenset(EXTERNAL_ID_PARAMS) | (
            {required_external_param} if required_external_param else set()
        )
        self.definition = runtime.definition
        self.n_practice = runtime.pages.n_practice
        self.ranking_size = runtime.definition.ranking_size
        self.positions = {
            block: {obj.id: obj.position for obj in layout.objects}
            for block, layout in runtime.layouts.items()
        }
        self._tables: dict[tuple[str, int], dict[int, float]] = {}
        self.labels = {
            block: {obj.id: obj.label for obj in layout.objects}
            for block, layout in runtime.layouts.items()
        }

    def distance_table(self, block: str, target_id: int) -> dict[int, float]:
        """Balanced distances to this target in this block's layout (computed once each)."""
        key = (block, target_id)
        if key not in self._tables:
            self._tables[key] = balanced_distance_table(target_id, self.positions[block])
        return self._tables[key]

    @cached_property
    def xi(self) -> dict[str, float]:
        return {
            block: clutteredness([obj.position for obj in layout.objects], variant=STUDY_XI_VARIANT)
            for block, layout in self.runtime.layouts.items()
        }

    @cached_property
    def motions(self) -> dict[tuple[str, int, str], MotionFacts]:
        sections = range(1, self.definition.n_sections + 1)
        return {
            key: MotionFacts(play_fractions={s: motion.play_fractions(s) for s in sections})
            for key, motion in self.runtime.motions.items()
        }

    @cached_property
    def answer_columns(self) -> dict[str, str]:
        """Question and demographics id (and an other option's text, <id>_text) -> its
        participants.csv column (the id itself, or answer_<id> when the id is also the name of
        a fixed column)."""
        fixed = {c.name for c in PARTICIPANT_COLUMNS}
        stored = []
        for q in self.definition.questions + self.definition.demographics:
            stored.append(q.id)
            if q.text_id is not None:
                stored.append(q.text_id)
        return {item: (f"answer_{item}" if item in fixed else item) for item in stored}

    @cached_property
    def declined_columns(self) -> dict[str, str]:
        """Number demographics id -> the participants.csv column saying it was declined
        ("Prefer not to say"): <column>_declined, so the number column holds numbers only."""
        return {
            q.id: f"{self.answer_columns[q.id]}{DECLINED_SUFFIX}"
            for q in self.definition.demographics
            if q.kind == "number"
        }

    @cached_property
    def number_items(self) -> frozenset[str]:
        return frozenset(
            q.id for q in self.definition.questions + self.definition.demographics
            if q.kind == "number"
        )  # fmt: skip

    @cached_property
    def answer_header(self) -> tuple[str, ...]:
        """participants.csv's answer columns in order, each <id>_declined after its number."""
        names: list[str] = []
        declined = {self.answer_columns[item]: name for item, name in self.declined_columns.items()}
        for column in self.answer_columns.values():
            names.append(column)
            if column in declined:
                names.append(declined[column])
        return tuple(names)


def whole_number(value: Any) -> Any:
    """A stored number answer as exported: 18, not 18.0 (other values as they are)."""
    if isinstance(value, float) and value.is_integer():
        return int(value)
    return value


@dataclass
class TrialData:
    """A trial with its plays and rankings as plain rows (attribute access, as the ORM's)."""

    position: int
    is_practice: bool
    block: str
    target_id: int
    planner: str
    plays: list[Any] = field(default_factory=list)  # rows: section, requested/started/ended_at
    rankings: list[Any] = field(default_factory=list)  # rows: section, ranking, times


@dataclass
class ParticipantData:
    """A participant (without relationships loaded) and their trials in schedule order."""

    participant: Participant
    trials: list[TrialData]


_TRIALS = select(
    Trial.id, Trial.participant_id, Trial.position, Trial.is_practice, Trial.block,
    Trial.target_id, Trial.planner,
)  # fmt: skip
_PLAYS = select(
    SectionPlay.trial_id, SectionPlay.section, SectionPlay.requested_at, SectionPlay.started_at,
    SectionPlay.ended_at, SectionPlay.start_time_fraction, SectionPlay.end_time_fraction,
    SectionPlay.start_path_fraction, SectionPlay.end_path_fraction,
)  # fmt: skip
_RANKINGS = select(
    Ranking.trial_id, Ranking.section, Ranking.ranking, Ranking.submitted_at,
    Ranking.response_time_ms, Ranking.client_response_time_ms,
)  # fmt: skip


def _batch(session: Session, after_id: int) -> list[ParticipantData]:
    """The next BATCH participants after this id, with trials, plays and rankings (Core rows:
    several times cheaper than ORM objects for the export's hundreds of thousands of rows)."""
    people = list(
        session.scalars(
            select(Participant)
            .where(Participant.id > after_id)
            .order_by(Participant.id)
            .limit(BATCH)
        )
    )
    if not people:
        return []
    low, high = people[0].id, people[-1].id
    in_batch = Trial.participant_id.between(low, high)
    trials: dict[int, TrialData] = {}
    by_participant: dict[int, list[TrialData]] = {p.id: [] for p in people}
    for row in session.execute(
        _TRIALS.where(in_batch).order_by(Trial.participant_id, Trial.position)
    ):
        trial = TrialData(row.position, row.is_practice, row.block, row.target_id, row.planner)
        trials[row.id] = trial
        by_participant[row.participant_id].append(trial)
    trial_ids = select(Trial.id).where(in_batch)
    for play in session.execute(
        _PLAYS.where(SectionPlay.trial_id.in_(trial_ids)).order_by(SectionPlay.section)
    ):
        trials[play.trial_id].plays.append(play)
    for ranking in session.execute(
        _RANKINGS.where(Ranking.trial_id.in_(trial_ids)).order_by(Ranking.section)
    ):
        trials[ranking.trial_id].rankings.append(ranking)
    return [ParticipantData(p, by_participant[p.id]) for p in people]


def participant_batches(session: Session) -> Iterator[list[ParticipantData]]:
    """Every participant with their trials, a batch at a time in id order (each batch is
    forgotten before the next is read)."""
    after = 0
    while True:
        batch = _batch(session, after)
        if not batch:
            return
        yield batch
        after = batch[-1].participant.id
        session.expunge_all()


_FRACTION_COLUMNS = {
    "section_start_time_fraction": "start_time_fraction",
    "section_end_time_fraction": "end_time_fraction",
    "section_start_path_fraction": "start_path_fraction",
    "section_end_path_fraction": "end_path_fraction",
}


def _play_fractions(play: Any, motion: MotionFacts | None, section: int) -> dict[str, Any]:
    """What the play before a ranking showed: as stored with the play; for plays stored
    before plays recorded it, what the study's motion shows now (None if it has gone)."""
    if play is not None and play.end_time_fraction is not None:
        return {column: getattr(play, name) for column, name in _FRACTION_COLUMNS.items()}
    values = motion.play_fractions.get(section) if motion else None
    return dict(zip(_FRACTION_COLUMNS, values or (None,) * 4, strict=True))


def response_rows(facts: StudyFacts, data: ParticipantData) -> Iterator[dict[str, Any]]:
    """responses.csv rows of one participant."""
    participant = data.participant
    kind = participant.kind
    size = facts.ranking_size
    for trial in data.trials:
        plays = {play.section: play for play in trial.plays}
        positions = facts.positions.get(trial.block)
        labels = facts.labels.get(trial.block, {})
        motion = facts.motions.get((trial.block, trial.target_id, trial.planner))
        for ranking in trial.rankings:
            ids = list(ranking.ranking)
            table = facts.distance_table(trial.block, trial.target_id) if positions else None
            scored = score_with_table(ids, trial.target_id, table) if table else None
            play = plays.get(ranking.section)
            row: dict[str, Any] = {
                "participant_id": pseudonym_of(participant.id),
                "kind": kind,
                "is_pilot": kind == ParticipantKind.PILOT,
                "is_simulated": kind == ParticipantKind.SIMULATED,
                "is_excluded": participant.excluded_at is not None,
                "is_practice": trial.is_practice,
                "trial_index": trial.position,
                "trial_number": None
                if trial.is_practice
                else trial.position - facts.n_practice + 1,
                "block": trial.block,
                "layout": facts.runtime.layouts[trial.block].name
                if trial.block in facts.runtime.layouts
                else None,
                "xi": facts.xi.get(trial.block),
                "target": labels.get(trial.target_id),
                "target_id": trial.target_id,
                "planner": trial.planner,
                "section": ranking.section,
                **_play_fractions(play, motion, ranking.section),
                "target_rank": scored.target_rank if scored else None,
                "correct": scored.correct if scored else None,
                "rank_distance_score": scored.score if scored else None,
                "rank_distance_complete": scored.complete if scored else None,
                "response_ms": ranking.response_time_ms,
                "client_response_ms": ranking.client_response_time_ms,
                "played_at": play.started_at if play else None,
                "submitted_at": ranking.submitted_at,
            }
            for k in range(1, size + 1):
                object_id = ids[k - 1] if k <= len(ids) else None
                row[f"rank_{k}"] = labels.get(object_id) if object_id is not None else None
                row[f"rank_{k}_id"] = object_id
                row[f"balanced_distance_{k}"] = (
                    scored.balanced_distances[k - 1] if scored and k <= len(ids) else None
                )
            yield row


def participant_row(
    facts: StudyFacts,
    participant: Participant,
    answers: Sequence[Answer],
    *,
    external_key: bytes | None,
) -> dict[str, Any]:
    """participants.csv row; `external_key` None keeps external ids, else hashes them."""

    def external(value: str | None) -> str | None:
        if value is None or external_key is None:
            return value
        return keyed_hash(external_key, value)

    duration = (
        (participant.completed_at - participant.created_at).total_seconds()
        if participant.completed_at
        else None
    )
    row: dict[str, Any] = {
        "participant_id": pseudonym_of(participant.id),
        "kind": participant.kind,
        "status": participant.status,
        "excluded": participant.excluded_at is not None,
        "exclusion_reason": participant.exclusion_reason,
        "block_order": ";".join(participant.block_order),
        "seed": participant.seed,
        "study_hash": participant.study_hash,
        "started": participant.created_at,
        "completed": participant.completed_at,
        "duration_s": duration,
        "external_id": external(participant.external_id),
        "check_webgl": None,
        "check_width": None,
        "check_height": None,
        "check_software_gl": None,
        "user_agent": participant.user_agent,
    }
    row.update(dict.fromkeys(facts.answer_header))
    for answer in answers:
        if answer.kind == StepKind.CHECK:
            row["check_webgl"] = answer.value.get("webgl")
            row["check_width"] = answer.value.get("width")
            row["check_height"] = answer.value.get("height")
            row["check_software_gl"] = answer.value.get("software_gl")
        elif answer.kind in (StepKind.QUESTION, StepKind.DEMOGRAPHICS):
            for item_id, value in answer.value.items():
                column = facts.answer_columns.get(item_id)
                if column is None:
                    continue
                declined = facts.declined_columns.get(item_id)
                if declined is not None:
                    row[declined] = value == PREFER_NOT_TO_SAY
                    if value == PREFER_NOT_TO_SAY:
                        value = None
                row[column] = whole_number(value) if item_id in facts.number_items else value
    for name, value in sorted((participant.url_params or {}).items()):
        row[f"url_{name}"] = external(str(value)) if name in facts.private_params else value
    return row


def event_rows(session: Session, participant_keys: Sequence[int]) -> Iterator[dict[str, Any]]:
    """events.csv rows of the participants with these database keys, in time order each."""
    for event in session.scalars(
        select(Event)
        .where(Event.participant_id.in_(participant_keys))
        .order_by(Event.participant_id, Event.at, Event.id)
    ):
        yield {
            "participant_id": pseudonym_of(event.participant_id),
            "at": event.at,
            "kind": event.kind,
            "detail": event.detail,
        }


def url_param_names(session: Session) -> list[str]:
    """Every link parameter any participant came with (participants.csv has a column each)."""
    names: set[str] = set()
    for params in session.scalars(select(Participant.url_params)):
        names.update((params or {}).keys())
    return sorted(names)


def response_header(facts: StudyFacts) -> list[str]:
    return [c.name for c in response_columns(facts.ranking_size)]


def load_frames(session: Session, runtime: StudyRuntime) -> tuple[Any, Any]:
    """(responses, participants) as pandas DataFrames for the analysis (external ids hashed
    with a throw-away key: the analysis never needs them)."""
    import pandas as pd

    facts = StudyFacts(runtime)
    responses: list[dict[str, Any]] = []
    participants: list[dict[str, Any]] = []
    for batch in participant_batches(session):
        for data in batch:
            participant = data.participant
            responses.extend(response_rows(facts, data))
            participants.append(
                {
                    "participant_id": pseudonym_of(participant.id),
                    "kind": participant.kind,
                    "status": participant.status,
                    "excluded": participant.excluded_at is not None,
                }
            )
    response_frame = pd.DataFrame(responses, columns=response_header(facts))
    participant_frame = pd.DataFrame(
        participants, columns=["participant_id", "kind", "status", "excluded"]
    )
    return response_frame, participant_frame


def iso(value: datetime | None) -> str:
    """A stored time as ISO 8601 in UTC with Z (millisecond precision); "" for none."""
    if value is None:
        return ""
    return value.astimezone(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")
