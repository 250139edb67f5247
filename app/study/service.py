"""The participant's flow on the server: enrol, play a section, rank, in the order of the steps.

Routes stay thin and call these. Every check happens before anything is written, and each
function runs in the caller's single transaction, so a rejected request stores nothing.
"""

from __future__ import annotations

import secrets
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from app import crud
from app.core.db import session_scope
from app.models import Participant, Ranking, SectionPlay, Trial, utcnow
from app.study.assignment import assign_schedule
from app.study.flow import Step
from app.study.runtime import StudyRuntime
from app.viewer.hub import PlaybackHub, ViewState

TOKEN_BYTES = 24  # 192 bits: unguessable participant links
SEED_MAX = 2**31 - 1


class StepConflict(Exception):
    """The request is valid but not what the participant's current step allows (HTTP 409)."""


class InvalidAnswer(Exception):
    """The answer itself is malformed for this trial (HTTP 422)."""


def new_token() -> str:
    """An unguessable URL-safe participant token."""
    return secrets.token_urlsafe(TOKEN_BYTES)


def enrol(
    session: Session, *, runtime: StudyRuntime, url_params: dict[str, Any], user_agent: str | None
) -> Participant:
    """Create a participant with a fresh seed and store their complete schedule."""
    seed = secrets.randbelow(SEED_MAX)
    schedule = assign_schedule(runtime.design, seed)
    participant = crud.create_participant(
        session,
        token=new_token(),
        seed=seed,
        study_hash=runtime.design.hash,
        schedule=schedule,
        url_params=url_params,
        user_agent=user_agent,
    )
    crud.add_event(session, participant_id=participant.id, kind="enrolled", detail={"seed": seed})
    return participant


def current_step(runtime: StudyRuntime, participant: Participant) -> Step:
    """The step the participant is on."""
    return runtime.steps[min(participant.step_index, len(runtime.steps) - 1)]


def _trial(participant: Participant, position: int) -> Trial:
    return participant.trials[position]


def _require_step(runtime: StudyRuntime, participant: Participant, wanted: Step) -> None:
    step = current_step(runtime, participant)
    if step != wanted:
        raise StepConflict(
            f"this participant is at step {_describe(step)}, not {_describe(wanted)}"
        )


def _describe(step: Step) -> str:
    if step.kind == "done":
        return "'done' (the study is complete)"
    return f"'{step.kind}' of trial {step.trial}, section {step.section}"


def view_for(runtime: StudyRuntime, participant: Participant) -> ViewState:
    """What the participant's 3D view shows at rest for their current step."""
    step = current_step(runtime, participant)
    if step.kind == "done":
        trial = participant.trials[-1]
        section = runtime.design.n_sections
        after = True
    else:
        assert step.trial is not None and step.section is not None
        trial, section, after = _trial(participant, step.trial), step.section, step.kind == "rank"
    motion = runtime.motion(trial.setup, trial.target_id, trial.planner)
    pose = motion.rest_after(section) if after else motion.rest_before(section)
    return ViewState(layout=runtime.layouts[trial.setup], arm_wxyz=pose)


def request_play(
    session: Session,
    *,
    runtime: StudyRuntime,
    hub: PlaybackHub,
    participant: Participant,
    trial: int,
    section: int,
) -> SectionPlay:
    """Queue the section the participant is due to watch; a repeat while it plays is a no-op."""
    _require_step(runtime, participant, Step("play", trial, section))
    row = _trial(participant, trial)
    existing = crud.get_play(session, trial_id=row.id, section=section)
    if existing is not None:
        return existing  # already queued or playing: the player holds it
    play = crud.create_play(session, trial_id=row.id, section=section)
    crud.add_event(
        session,
        participant_id=participant.id,
        kind="playback_requested",
        detail={"trial": trial, "section": section},
    )
    motion = runtime.motion(row.setup, row.target_id, row.planner)
    session.commit()  # the player's callbacks need the row to exist
    hub.play(
        participant.token,
        play_id=play.id,
        view=ViewState(layout=runtime.layouts[row.setup], arm_wxyz=motion.rest_before(section)),
        arm_wxyz=motion.section_samples(section),
    )
    return play


def submit_ranking(
    session: Session,
    *,
    runtime: StudyRuntime,
    participant: Participant,
    trial: int,
    section: int,
    ranking: list[int],
    client_response_time_ms: int | None,
) -> tuple[Ranking, bool]:
    """Store the ranking of the current rank step; returns (row, created).

    Resending exactly the stored ranking returns it again (a retried request); anything else
    for a step that is not the current one is a StepConflict.
    """
    if not 0 <= trial < len(participant.trials):
        raise InvalidAnswer(f"trial {trial} does not exist for this participant")
    row = _trial(participant, trial)
    stored = crud.get_ranking(session, trial_id=row.id, section=section)
    if stored is not None:
        if stored.ranking == ranking:
            return stored, False
        raise StepConflict(f"trial {trial}, section {section} was already ranked")
    _require_step(runtime, participant, Step("rank", trial, section))
    _validate_ranking(runtime, row, ranking)
    play = crud.get_play(session, trial_id=row.id, section=section)
    assert play is not None and play.ended_at is not None  # the rank step follows a played section
    now = utcnow()
    stored = crud.create_ranking(
        session,
        trial_id=row.id,
        section=section,
        ranking=ranking,
        submitted_at=now,
        response_time_ms=max(0, round((now - play.ended_at).total_seconds() * 1000)),
        client_response_time_ms=client_response_time_ms,
    )
    _advance(session, runtime=runtime, participant=participant, at=now)
    return stored, True


def _validate_ranking(runtime: StudyRuntime, trial: Trial, ranking: list[int]) -> None:
    size = runtime.design.ranking_size
    if len(ranking) != size:
        raise InvalidAnswer(f"a ranking lists exactly {size} object ids, got {len(ranking)}")
    if len(set(ranking)) != len(ranking):
        raise InvalidAnswer("each object may be ranked only once; the ranks must be distinct")
    known = {obj.id for obj in runtime.layouts[trial.setup].objects}
    unknown = sorted(set(ranking) - known)
    if unknown:
        raise InvalidAnswer(f"unknown object ids {unknown}; this table has objects {sorted(known)}")


def _advance(
    session: Session, *, runtime: StudyRuntime, participant: Participant, at: datetime
) -> None:
    participant.step_index = min(participant.step_index + 1, len(runtime.steps) - 1)
    if runtime.steps[participant.step_index].kind == "done" and participant.completed_at is None:
        participant.completed_at = at
        crud.add_event(session, participant_id=participant.id, kind="completed")


@dataclass
class PlaybackRecorder:
    """Stores the player's milestones (called on the hub's callback thread)."""

    factory: sessionmaker[Session]
    runtime: StudyRuntime

    def on_started(self, token: str, play_id: int, at: datetime) -> None:
        with session_scope(self.factory) as session:
            play = session.get(SectionPlay, play_id)
            if play is None:
                return
            play.started_at = at
            crud.add_event(
                session,
                participant_id=play.trial.participant_id,
                kind="playback_started",
                detail={"trial": play.trial.position, "section": play.section},
            )

    def on_ended(self, token: str, play_id: int, at: datetime) -> None:
        with session_scope(self.factory) as session:
            play = session.get(SectionPlay, play_id)
            if play is None:
                return
            play.ended_at = at
            participant = crud.get_participant_for_update(session, token=token)
            assert participant is not None
            crud.add_event(
                session,
                participant_id=participant.id,
                kind="playback_ended",
                detail={"trial": play.trial.position, "section": play.section},
            )
            if current_step(self.runtime, participant) == Step(
                "play", play.trial.position, play.section
            ):
                _advance(session, runtime=self.runtime, participant=participant, at=at)

    def on_aborted(self, token: str, play_id: int, at: datetime, reason: str) -> None:
        with session_scope(self.factory) as session:
            play = session.get(SectionPlay, play_id)
            if play is None:
                return
            crud.add_event(
                session,
                participant_id=play.trial.participant_id,
                kind="playback_aborted",
                detail={"trial": play.trial.position, "section": play.section, "reason": reason},
            )
            session.delete(play)


def recover_interrupted_plays(factory: sessionmaker[Session]) -> int:
    """At start-up: sections that never finished (server stopped) become playable again."""
    with session_scope(factory) as session:
        plays = crud.delete_unfinished_plays(session)
        for play in plays:
            crud.add_event(
                session,
                participant_id=play.trial.participant_id,
                kind="playback_interrupted",
                detail={"trial": play.trial.position, "section": play.section},
            )
        return len(plays)


def participant_state(
    session: Session, *, runtime: StudyRuntime, hub: PlaybackHub, participant: Participant
) -> dict[str, Any]:
    """Everything the participant page needs to render the current step."""
    step = current_step(runtime, participant)
    trial_info = None
    playback = "idle"
    if step.kind != "done":
        assert step.trial is not None and step.section is not None
        row = _trial(participant, step.trial)
        layout = runtime.layouts[row.setup]
        trial_info = {
            "position": row.position,
            "objects": [
                {"id": obj.id, "label": obj.label, "color": obj.color} for obj in layout.objects
            ],
        }
        if step.kind == "play":
            play = crud.get_play(session, trial_id=row.id, section=step.section)
            if play is not None:
                playback = "playing" if play.started_at is not None else "waiting_for_viewer"
    total = len(runtime.steps) - 1
    return {
        "token": participant.token,
        "step": {"kind": step.kind, "trial": step.trial, "section": step.section},
        "progress": {"done": min(participant.step_index, total), "total": total},
        "n_trials": len(participant.trials),
        "n_sections": runtime.design.n_sections,
        "ranking_size": runtime.design.ranking_size,
        "trial": trial_info,
        "playback": playback,
        "viewers": hub.viewer_count(participant.token),
        "completed": participant.completed_at is not None,
    }
