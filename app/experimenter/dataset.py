"""The study's data as export rows: responses (one per ranking), participants, events.

Participants are read a batch at a time (ids ascending), so a study of any size is exported in
bounded memory. Rows are plain dicts keyed by the names in app/experimenter/columns.py; values
are Python values (times as aware datetimes); the writers format them.
"""

from __future__ import annotations

import hashlib
import hmac
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from functools import cached_property
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session, selectinload

from app.experimenter.columns import PARTICIPANT_COLUMNS, response_columns
from app.experimenter.preview import STUDY_XI_VARIANT
from app.experimenter.scores import score_ranking
from app.models import Answer, Event, Participant, Trial
from app.study.enrolment import EXTERNAL_ID_PARAMS
from app.study.runtime import StudyRuntime
from app.vocabulary import ParticipantKind
from planners import clutteredness

BATCH = 200  # participants read at a time
EXTERNAL_ID_HASH_CHARS = 16


def participant_id(number: int) -> str:
    """The export's pseudonymous id of a participant (their row number), e.g. "P00017"."""
    return f"P{number:05d}"


def keyed_hash(key: bytes, value: str) -> str:
    """An external id replaced by HMAC-SHA256 under the study's export key (hex, shortened)."""
    return hmac.new(key, value.encode("utf-8"), hashlib.sha256).hexdigest()[:EXTERNAL_ID_HASH_CHARS]


@dataclass(frozen=True)
class MotionFacts:
    """Per (block, target, planner): where each section ends, in time and in path length."""

    time_fraction: dict[int, float]
    path_fraction: dict[int, float]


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
        self.labels = {
            block: {obj.id: obj.label for obj in layout.objects}
            for block, layout in runtime.layouts.items()
        }

    @cached_property
    def xi(self) -> dict[str, float]:
        return {
            block: clutteredness([obj.position for obj in layout.objects], variant=STUDY_XI_VARIANT)
            for block, layout in self.runtime.layouts.items()
        }

    @cached_property
    def motions(self) -> dict[tuple[str, int, str], MotionFacts]:
        facts = {}
        for key, motion in self.runtime.motions.items():
            trajectory = motion.trajectory
            steps = np.linalg.norm(np.diff(trajectory.p_base_gripper, axis=0), axis=1)
            arc = np.concatenate([[0.0], np.cumsum(steps)])
            n_sections = self.definition.n_sections
            ends = {s: trajectory.section_slice(s)[1] for s in range(1, n_sections + 1)}
            total_t, total_arc = float(trajectory.t[-1]), float(arc[-1])
            facts[key] = MotionFacts(
                time_fraction={s: float(trajectory.t[i]) / total_t for s, i in ends.items()},
                path_fraction={
                    s: float(arc[i]) / total_arc if total_arc > 0 else 1.0 for s, i in ends.items()
                },
            )
        return facts

    @cached_property
    def answer_columns(self) -> dict[str, str]:
        """Question and demographics id -> its participants.csv column (the id itself, or
        answer_<id> when the id is also the name of a fixed column)."""
        fixed = {c.name for c in PARTICIPANT_COLUMNS}
        return {
            q.id: (f"answer_{q.id}" if q.id in fixed else q.id)
            for q in self.definition.questions + self.definition.demographics
        }


def _participants(session: Session, after_id: int, *, with_trials: bool) -> list[Participant]:
    statement = (
        select(Participant).where(Participant.id > after_id).order_by(Participant.id).limit(BATCH)
    )
    if with_trials:
        statement = statement.options(
            selectinload(Participant.trials).selectinload(Trial.rankings),
            selectinload(Participant.trials).selectinload(Trial.plays),
        )
    return list(session.scalars(statement))


def participant_batches(
    session: Session, *, with_trials: bool = True
) -> Iterator[list[Participant]]:
    """Every participant, a batch at a time in id order (the session forgets each batch)."""
    after = 0
    while True:
        batch = _participants(session, after, with_trials=with_trials)
        if not batch:
            return
        yield batch
        after = batch[-1].id
        session.expunge_all()  # bounded memory: the next batch replaces this one


def response_rows(facts: StudyFacts, participant: Participant) -> Iterator[dict[str, Any]]:
    """responses.csv rows of one participant (loaded with trials, rankings and plays)."""
    kind = participant.kind
    size = facts.ranking_size
    for trial in participant.trials:
        plays = {play.section: play for play in trial.plays}
        positions = facts.positions.get(trial.block)
        labels = facts.labels.get(trial.block, {})
        motion = facts.motions.get((trial.block, trial.target_id, trial.planner))
        for ranking in trial.rankings:
            ids = list(ranking.ranking)
            scored = score_ranking(ids, trial.target_id, positions) if positions else None
            play = plays.get(ranking.section)
            row: dict[str, Any] = {
                "participant_id": participant_id(participant.id),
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
                "section_end_time_fraction": motion.time_fraction.get(ranking.section)
                if motion
                else None,
                "section_end_path_fraction": motion.path_fraction.get(ranking.section)
                if motion
                else None,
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
        "participant_id": participant_id(participant.id),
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
        "user_agent": participant.user_agent,
    }
    row.update(dict.fromkeys(facts.answer_columns.values()))
    for answer in answers:
        if answer.kind == "check":
            row["check_webgl"] = answer.value.get("webgl")
            row["check_width"] = answer.value.get("width")
            row["check_height"] = answer.value.get("height")
        elif answer.kind in ("question", "demographics"):
            for item_id, value in answer.value.items():
                column = facts.answer_columns.get(item_id)
                if column is not None:
                    row[column] = value
    for name, value in sorted((participant.url_params or {}).items()):
        row[f"url_{name}"] = external(str(value)) if name in facts.private_params else value
    return row


def answers_by_participant(
    session: Session, participant_ids: Sequence[int]
) -> dict[int, list[Answer]]:
    """The answers of these participants in step order."""
    out: dict[int, list[Answer]] = {pid: [] for pid in participant_ids}
    for answer in session.scalars(
        select(Answer)
        .where(Answer.participant_id.in_(participant_ids))
        .order_by(Answer.participant_id, Answer.step_index)
    ):
        out[answer.participant_id].append(answer)
    return out


def event_rows(session: Session, participant_ids: Sequence[int]) -> Iterator[dict[str, Any]]:
    """events.csv rows of these participants, in time order per participant."""
    for event in session.scalars(
        select(Event)
        .where(Event.participant_id.in_(participant_ids))
        .order_by(Event.participant_id, Event.at, Event.id)
    ):
        yield {
            "participant_id": participant_id(event.participant_id),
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
        for participant in batch:
            responses.extend(response_rows(facts, participant))
            participants.append(
                {
                    "participant_id": participant_id(participant.id),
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
