"""A synthetic study population written straight into the database, for dashboard benchmarks
and screenshots: thousands of participants in every state, with schedules as the study
assigns them, plays, rankings, answers and events (a few bulk statements per thousand).

The rankings here are random draws, not a model of observers (that is the simulator's job);
every participant is of kind "simulated" unless told otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

import numpy as np
from sqlalchemy import insert, select

from app.core.db import Database
from app.models import Answer, Event, Participant, Ranking, SectionPlay, Trial
from app.study.assignment import assign_schedule
from app.study.enrolment import new_token
from app.study.flow import Step
from app.study.runtime import StudyRuntime
from app.study.step_pages import questions_of
from app.vocabulary import EventKind, ParticipantKind, ParticipantStatus, StepKind

BATCH = 500  # participants per transaction
# Shares of the population by how far they got.
SHARES = {"completed": 0.6, "declined": 0.08, "stalled": 0.12, "in_progress": 0.2}
SECONDS_PER_STEP = 9.0
# SectionPlay columns, in the order of PlayableMotion.play_fractions.
PLAY_FRACTIONS = (
    "start_time_fraction",
    "end_time_fraction",
    "start_path_fraction",
    "end_path_fraction",
)


@dataclass(frozen=True)
class Population:
    participants: int
    rows: int  # all rows written


def populate(
    db: Database,
    runtime: StudyRuntime,
    n: int,
    *,
    now: datetime,
    seed: int = 0,
    kind: str = ParticipantKind.SIMULATED,
    external_ids: bool = True,
) -> Population:
    """Write `n` participants spread over the last day in every state. Returns the counts."""
    if n < 0:
        raise ValueError(f"n must be non-negative, got {n}")
    if kind not in tuple(ParticipantKind):
        raise ValueError(f"kind must be one of {', '.join(ParticipantKind)}, got {kind!r}")
    rng = np.random.default_rng(seed)
    states = rng.choice(list(SHARES), size=n, p=list(SHARES.values()))
    rows = 0
    for start in range(0, n, BATCH):
        batch = [
            _person(runtime, rng, now, str(states[i]), kind, i if external_ids else None)
            for i in range(start, min(n, start + BATCH))
        ]
        rows += _write(db, runtime, batch)
    return Population(participants=n, rows=rows)


def _person(
    runtime: StudyRuntime,
    rng: np.random.Generator,
    now: datetime,
    state: str,
    kind: str,
    number: int | None,
) -> dict[str, Any]:
    steps = runtime.steps
    seed = int(rng.integers(2**31 - 1))
    schedule = assign_schedule(runtime.definition, seed)
    last = len(steps) - 1
    step_index = {
        "completed": last,
        "declined": 0,
        "stalled": int(rng.integers(1, last)),
        "in_progress": int(rng.integers(1, last)),
    }[state]
    started = now - timedelta(seconds=float(rng.uniform(600, 86_400)))
    duration = timedelta(seconds=step_index * SECONDS_PER_STEP * float(rng.uniform(0.6, 1.8)))
    if state == "in_progress":
        started = now - duration - timedelta(seconds=float(rng.uniform(1, 60)))
    seen = started + duration
    return {
        "participant": {
            "token": new_token(),
            "seed": seed,
            "study_hash": runtime.definition.hash,
            "url_params": {"PROLIFIC_PID": f"sim{number:05d}"} if number is not None else {},
            "user_agent": "synthetic",
            "step_index": step_index,
            "created_at": started,
            "completed_at": seen if state in ("completed", "declined") else None,
            "kind": kind,
            "external_id": f"PROLIFIC_PID:sim{number:05d}" if number is not None else None,
            "block_order": list(schedule.block_order),
            "status": {
                "completed": ParticipantStatus.COMPLETED,
                "declined": ParticipantStatus.DECLINED,
            }.get(state, ParticipantStatus.IN_PROGRESS),
            "step_started_at": seen,
            "last_seen_at": seen,
        },
        "schedule": schedule,
        "step_index": step_index,
        "started": started,
        "seen": seen,
        "rng": rng,
    }


def _write(db: Database, runtime: StudyRuntime, batch: list[dict[str, Any]]) -> int:
    """One transaction: the participants, then their trials, then everything hung on trials."""
    with db.write() as session:
        connection = session.connection()
        ids = []
        for person in batch:  # one by one: executemany returns no keys on every backend
            key = connection.execute(
                insert(Participant).values(**person["participant"])
            ).inserted_primary_key
            assert key is not None
            ids.append(int(key[0]))
        trials: list[dict[str, Any]] = []
        hung: list[tuple[int, int, str, dict[str, Any]]] = []  # (pid, position, table, row)
        answers: list[dict[str, Any]] = []
        events: list[dict[str, Any]] = []
        for pid, person in zip(ids, batch, strict=True):
            history = _history(runtime, pid, person)
            trials.extend(history["trials"])
            hung.extend(history["hung"])
            answers.extend(history["answers"])
            events.extend(history["events"])
        if trials:
            connection.execute(insert(Trial), trials)
        trial_ids = {
            (row.participant_id, row.position): row.id
            for row in connection.execute(
                select(Trial.id, Trial.participant_id, Trial.position).where(
                    Trial.participant_id.in_(ids)
                )
            )
        }
        plays = [
            {**row, "trial_id": trial_ids[(pid, pos)]}
            for pid, pos, t, row in hung
            if t == StepKind.PLAY
        ]
        rankings = [
            {**row, "trial_id": trial_ids[(pid, pos)]}
            for pid, pos, t, row in hung
            if t == StepKind.RANK
        ]
        for table, values in (
            (SectionPlay, plays),
            (Ranking, rankings),
            (Answer, answers),
            (Event, events),
        ):
            if values:
                connection.execute(insert(table), values)
    return len(ids) + len(trials) + len(plays) + len(rankings) + len(answers) + len(events)


def _answer_value(runtime: StudyRuntime, step: Step, rng: np.random.Generator) -> dict[str, Any]:
    if step.kind == StepKind.CONSENT:
        return {"agree": True}
    if step.kind == StepKind.CHECK:
        return {"webgl": True, "width": int(rng.choice([1280, 1440, 1920])), "height": 900}
    if step.kind == StepKind.INSTRUCTIONS:
        return {}
    questions = questions_of(runtime.definition, step)
    value: dict[str, Any] = {}
    for question in questions:
        if question.kind == "choice":
            value[question.id] = question.options[int(rng.integers(len(question.options)))]
        elif question.kind == "number":
            low = question.min if question.min is not None else 18
            high = question.max if question.max is not None else low + 50
            value[question.id] = int(rng.uniform(low, min(high, low + 50)))
        else:
            value[question.id] = "It moved around the other objects before reaching."
    return value


def _history(runtime: StudyRuntime, pid: int, person: dict[str, Any]) -> dict[str, list[Any]]:
    """Trials, plays and rankings up to the participant's step, their answers and events."""
    rng: np.random.Generator = person["rng"]
    schedule = person["schedule"]
    at: datetime = person["started"]
    step_s = (person["seen"] - at).total_seconds() / max(1, person["step_index"])
    out: dict[str, list[Any]] = {"trials": [], "hung": [], "answers": [], "events": []}
    for spec in schedule.trials:
        out["trials"].append(
            {"participant_id": pid, "position": spec.position, "block": spec.block,
             "target_id": spec.target_id, "planner": spec.planner,
             "is_practice": spec.is_practice}
        )  # fmt: skip
    out["events"].append(
        {"participant_id": pid, "at": at, "kind": EventKind.ENROLLED, "detail": {"synthetic": True}}
    )
    declined = person["participant"]["status"] == ParticipantStatus.DECLINED
    for index, step in enumerate(runtime.steps[: max(person["step_index"], 1 if declined else 0)]):
        done = at + timedelta(seconds=step_s)
        ms = int(step_s * 1000 * rng.uniform(0.4, 1.0))  # the rest of the step is watching
        if step.kind == StepKind.PLAY:
            assert step.trial is not None and step.section is not None
            spec = schedule.trials[step.trial]
            fractions = runtime.motion(spec.block, spec.target_id, spec.planner).play_fractions(
                step.section
            )
            out["hung"].append(
                (pid, step.trial, StepKind.PLAY,
                 {"section": step.section, "requested_at": at, "started_at": at, "ended_at": done,
                  **dict(zip(PLAY_FRACTIONS, fractions, strict=True))})
            )  # fmt: skip
            out["events"].append(
                {"participant_id": pid, "at": done, "kind": EventKind.PLAYBACK_ENDED,
                 "detail": {"trial": step.trial, "section": step.section}}
            )  # fmt: skip
        elif step.kind == StepKind.RANK:
            assert step.trial is not None
            spec = schedule.trials[step.trial]
            ids = [obj.id for obj in runtime.layouts[spec.block].objects]
            size = runtime.definition.ranking_size
            ranking = [int(i) for i in rng.permutation(ids)[:size]]
            out["hung"].append(
                (pid, step.trial, StepKind.RANK,
                 {"section": step.section, "ranking": ranking, "submitted_at": done,
                  "response_time_ms": ms, "client_response_time_ms": ms - 40})
            )  # fmt: skip
        elif step.kind != StepKind.DONE:
            value = {"agree": False} if declined else _answer_value(runtime, step, rng)
            out["answers"].append(
                {"participant_id": pid, "step_index": index, "kind": step.kind,
                 "item": step.item, "value": value, "submitted_at": done,
                 "response_time_ms": ms}
            )  # fmt: skip
        at = done
    return out
