"""Playback records: the player's milestones stored, what a view shows, restarts recovered."""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from sqlalchemy import Row
from sqlalchemy.orm import Session

from app import crud
from app.core.db import Database, DatabaseBusy
from app.study.flow import Step
from app.study.ownership import played_elsewhere
from app.study.runtime import StudyRuntime
from app.study.steps import advance, current_step, trial_at
from app.viewer.hub import Milestone, ViewState
from app.vocabulary import MILESTONE_EVENTS, EventKind, MilestoneKind, StepKind

log = logging.getLogger(__name__)

# Storing milestones is idempotent, so a busy database is retried this often.
MILESTONE_ATTEMPTS = 5
MILESTONE_RETRY_S = 0.2


def view_for(
    session: Session, runtime: StudyRuntime, *, participant_id: int, step_index: int
) -> ViewState:
    """What the participant's 3D view shows at rest at this step."""
    step_index = min(step_index, len(runtime.steps) - 1)
    # The table of the trial at hand, else of the last trial before this step, else the first.
    position, section, after = 0, 1, False
    for index in range(step_index, -1, -1):
        step = runtime.steps[index]
        if step.trial is not None and step.section is not None:
            position, section = step.trial, step.section
            after = index < step_index or step.kind == StepKind.RANK
            break
    trial = trial_at(session, participant_id, position)
    motion = runtime.motion(trial.block, trial.target_id, trial.planner)
    pose = motion.rest_after(section) if after else motion.rest_before(section)
    return ViewState(
        layout=runtime.layouts[trial.block],
        arm_wxyz=pose,
        camera=runtime.definition.camera_of(trial.block),
    )


def view_of_token(db: Database, runtime: StudyRuntime, token: str) -> ViewState | None:
    """`view_for` the participant with this token (None if unknown), in its own read."""
    with db.read() as session:
        participant = crud.get_participant_row(session, token=token)
        if participant is None:
            return None
        return view_for(
            session, runtime, participant_id=participant.id, step_index=participant.step_index
        )


@dataclass(frozen=True)
class PlaybackRecorder:
    """Stores the player's milestones, a batch in one transaction (on the hub's milestone
    thread), and tells the hub what to show next: after a reach, the next trial's table.

    `process` is this server process: a play another process has taken over since (it may
    even have the same id, SQLite reuses the ids of deleted rows) is not this player's."""

    db: Database
    runtime: StudyRuntime
    process: str | None = None

    def record(self, milestones: Sequence[Milestone]) -> dict[str, ViewState]:
        for attempt in range(1, MILESTONE_ATTEMPTS + 1):
            try:
                return self.db.call(lambda: self._store_all(milestones))
            except DatabaseBusy:  # idempotent: a milestone stored twice changes nothing
                if attempt == MILESTONE_ATTEMPTS:
                    raise
                log.warning("database busy storing playback milestones; retrying")
                time.sleep(MILESTONE_RETRY_S * attempt)
        return {}

    def _store_all(self, milestones: Sequence[Milestone]) -> dict[str, ViewState]:
        """One transaction, a few statements however long the batch (each a round trip on
        PostgreSQL): the plays, then the participants whose section ended, read at once."""
        with self.db.write() as session:
            plays = crud.get_plays_by_id(session, play_ids=[m.play_id for m in milestones])
            known = [
                m
                for m in milestones
                if m.play_id in plays
                and not played_elsewhere(plays[m.play_id].process, self.process)
            ]
            events: list[tuple[int, EventKind, dict[str, Any]]] = []
            for milestone in known:
                play = plays[milestone.play_id]
                detail: dict[str, Any] = {"trial": play.position, "section": play.section}
                if milestone.kind == MilestoneKind.ABORTED:
                    detail["reason"] = milestone.reason
                events.append((play.participant_id, MILESTONE_EVENTS[milestone.kind], detail))
            by_kind = {kind: [m for m in known if m.kind == kind] for kind in MilestoneKind}
            crud.set_plays_started(
                session, started=[(m.play_id, m.at) for m in by_kind[MilestoneKind.STARTED]]
            )
            crud.set_plays_ended(
                session, ended=[(m.play_id, m.at) for m in by_kind[MilestoneKind.ENDED]]
            )
            crud.delete_plays(session, play_ids=[m.play_id for m in by_kind[MilestoneKind.ABORTED]])
            crud.add_events(session, events=events)  # the log in order: these, then completions
            participants = crud.get_participant_rows(
                session, tokens=[m.token for m in by_kind[MilestoneKind.ENDED]], for_update=True
            )
            shows: dict[str, ViewState] = {}
            for milestone in by_kind[MilestoneKind.ENDED]:
                participant = participants.get(milestone.token)
                if participant is not None:
                    view = self._advance_past(
                        session, participant, plays[milestone.play_id], milestone
                    )
                    if view is not None:
                        shows[milestone.token] = view
        return shows

    def _advance_past(
        self, session: Session, participant: Row, play: Row, milestone: Milestone
    ) -> ViewState | None:
        """The section was seen to its end: on to the next step (if still at this one)."""
        if current_step(self.runtime, participant.step_index) != Step(
            StepKind.PLAY, play.position, play.section
        ):
            return None
        upcoming = advance(session, runtime=self.runtime, participant=participant, at=milestone.at)
        if upcoming.kind == StepKind.PLAY and upcoming.section == 1:
            # The reach is over: set the next table and the home pose now, not when the
            # participant presses Play (which would make the arm jump at the start).
            return view_for(
                session,
                self.runtime,
                participant_id=participant.id,
                step_index=participant.step_index + 1,
            )
        return None


def recover_interrupted_plays(db: Database, *, process: str | None = None) -> int:
    """At start-up: sections that never finished (server stopped) become playable again.

    With `process` (this server's name) only its own and those of no process: when several
    processes serve one database, the others' unfinished sections are playing right now.
    (Those of a process that never comes back are taken over when their participants press
    Play on another, see `steps.request_play`.)"""
    with db.write() as session:
        plays = crud.delete_unfinished_plays(session, process=process)
        crud.add_events(
            session,
            events=[
                (
                    play.participant_id,
                    EventKind.PLAYBACK_INTERRUPTED,
                    {"trial": play.position, "section": play.section},
                )
                for play in plays
            ],
        )
        return len(plays)
