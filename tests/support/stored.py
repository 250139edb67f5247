"""What the database holds per participant, to compare with what the server acknowledged."""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import create_engine, text

from app.simulate.walker import ParticipantRun


@dataclass
class StoredParticipant:
    rankings: dict[tuple[int, int], list[int]] = field(default_factory=dict)
    answers: dict[int, Any] = field(default_factory=dict)
    schedule: list[tuple[int, str, int, str]] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=lambda: defaultdict(int))


def read_stored(database_url: str) -> dict[str, StoredParticipant]:
    """Every participant's rankings, answers and schedule, by token (rows counted too)."""
    engine = create_engine(database_url)
    stored: dict[str, StoredParticipant] = defaultdict(StoredParticipant)
    with engine.connect() as connection:
        for token, position, section, ranking in connection.execute(
            text(
                "SELECT p.token, t.position, r.section, r.ranking FROM rankings r "
                "JOIN trials t ON t.id = r.trial_id JOIN participants p ON p.id = t.participant_id"
            )
        ):
            entry = stored[token]
            entry.counts["rankings"] += 1
            entry.rankings[(position, section)] = _json(ranking)
        for token, step, value in connection.execute(
            text(
                "SELECT p.token, a.step_index, a.value FROM answers a "
                "JOIN participants p ON p.id = a.participant_id"
            )
        ):
            entry = stored[token]
            entry.counts["answers"] += 1
            entry.answers[step] = _json(value)
        for token, position, block, target, planner in connection.execute(
            text(
                "SELECT p.token, t.position, t.block, t.target_id, t.planner FROM trials t "
                "JOIN participants p ON p.id = t.participant_id ORDER BY p.token, t.position"
            )
        ):
            stored[token].schedule.append((position, block, target, planner))
    engine.dispose()
    return dict(stored)


def _json(value: Any) -> Any:
    return json.loads(value) if isinstance(value, str) else value


def check_acknowledged(runs: list[ParticipantRun], stored: dict[str, StoredParticipant]) -> int:
    """Asserts every acknowledged ranking and answer is stored once and nothing else is;
    returns the number of acknowledged submissions."""
    acknowledged = 0
    for run in runs:
        assert run.token is not None, run.error
        entry = stored[run.token]
        assert entry.rankings == run.rankings, f"{run.token}: rankings differ"
        assert entry.answers == run.answers, f"{run.token}: answers differ"
        assert entry.counts["rankings"] == len(run.rankings)
        assert entry.counts["answers"] == len(run.answers)
        acknowledged += len(run.rankings) + len(run.answers)
    return acknowledged
