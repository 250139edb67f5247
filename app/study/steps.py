"""The step machine: what a participant may do at their current step, and moving on.

Routes stay thin and call these. Every check happens before anything is written, and each
function runs in the caller's single write transaction (whose data access locks the
participant's row), so a rejected request stores nothing. A retried submission (same
idempotency key and the same body, or the same answer again) returns what was stored; anything
else for a step already answered is refused with the stored answer (SubmissionConflict).

`participant` is the row of `crud.get_participant_row`; it is not updated in place.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from typing import Any

import numpy as np
from sqlalchemy import Row
from sqlalchemy.orm import Session

from app import crud
from app.models import utcnow
from app.study.answers import ANSWER_STEPS, normalise_answer
from app.study.errors import InvalidAnswer, StepConflict, SubmissionConflict
from app.study.flow import Step
from app.study.ownership import played_elsewhere
from app.study.runtime import StudyRuntime
from app.viewer.hub import PlaybackHub, ViewState
from app.vocabulary import EventKind, ParticipantStatus, StepKind


def current_step(runtime: StudyRuntime, step_index: int) -> Step:
    """The step at this index (the last one, done, for anything past it)."""
    return runtime.steps[min(step_index, len(runtime.steps) - 1)]


def describe_step(step: Step) -> str:
    """The step in words, for messages."""
    if step.kind == StepKind.DONE:
        return "'done' (the study is complete)"
    if step.kind in (StepKind.PLAY, StepKind.RANK):
        return f"'{step.kind}' of trial {step.trial}, section {step.section}"
    return f"'{step.kind}'" + (f" ({step.item})" if step.item else "")


def check_active(runtime: StudyRuntime, participant: Row) -> None:
    """StepConflict unless the participant may still take steps of this study."""
    if participant.status == ParticipantStatus.DECLINED:
        raise StepConflict("this participant declined to take part; the study has ended")
    if participant.study_hash != runtime.definition.hash:
        raise StepConflict(
            "the study definition changed after this participant enrolled; "
            "please contact the experimenter"
        )


def _require_step(runtime: StudyRuntime, participant: Row, wanted: Step) -> None:
    check_active(runtime, participant)
    step = current_step(runtime, participant.step_index)
    if step != wanted:
        raise StepConflict(
            f"this participant is at step {describe_step(step)}, not {describe_step(wanted)}"
        )


def trial_at(session: Session, participant_id: int, position: int) -> Row:
    """The participant's trial at this schedule position, or InvalidAnswer."""
    trial = crud.get_trial(session, participant_id=participant_id, position=position)
    if trial is None:
        raise InvalidAnswer(f"trial {position} does not exist for this participant")
    return trial


def _ms_since(start: datetime, now: datetime) -> int:
    return max(0, round((now - start).total_seconds() * 1000))


def advance(session: Session, *, runtime: StudyRuntime, participant: Row, at: datetime) -> Step:
    """Move the participant to their next step (completing the study at 'done'); returns it."""
    index = min(participant.step_index + 1, len(runtime.steps) - 1)
    crud.set_participant_step(
        session, participant_id=participant.id, step_index=index, step_started_at=at
    )
    step = runtime.steps[index]
    if step.kind == StepKind.DONE and participant.completed_at is None:
        crud.set_participant_status(
            session,
            participant_id=participant.id,
            status=ParticipantStatus.COMPLETED,
            completed_at=at,
        )
        crud.add_event(session, participant_id=participant.id, kind=EventKind.COMPLETED)
    return step


@dataclass(frozen=True)
class PlayOrder:
    """A section to hand to the player once its row is committed."""

    token: str
    play_id: int
    view: ViewState
    arm_wxyz: np.ndarray  # Shape: (S, 7, 4)


def request_play(
    session: Session,
    *,
    runtime: StudyRuntime,
    participant: Row,
    position: int,
    section: int,
    process: str | None = None,
) -> PlayOrder | None:
    """Record the request of the section (of the trial at schedule `position`) the participant
    is due to watch, played by `process`.

    Returns the order to start with `start_playback` after the commit (the player's callbacks
    need the row), or None when the section is already queued or playing (a repeat).

    A section another process was playing is taken over: the participant's requests come here
    now (that process stopped, or the proxy moved them), so its play is cleared, logged as
    interrupted, and played again here. Should the other process still be playing it, its
    milestones name a play that is gone and are ignored.
    """
    _require_step(runtime, participant, Step(StepKind.PLAY, position, section))
    trial = trial_at(session, participant.id, position)
    existing = crud.get_play(session, trial_id=trial.id, section=section)
    if existing is not None:
        if existing.ended_at is not None or not played_elsewhere(existing.process, process):
            return None  # already queued or playing: the player holds it
        crud.delete_plays(session, play_ids=[existing.id])
        crud.add_event(
            session,
            participant_id=participant.id,
            kind=EventKind.PLAYBACK_INTERRUPTED,
            detail={"trial": position, "section": section, "reason": "moved to another process"},
        )
    motion = runtime.motion(trial.block, trial.target_id, trial.planner)
    play_id = crud.create_play(
        session,
        trial_id=trial.id,
        section=section,
        fractions=motion.play_fractions(section),
        process=process,
    )
    crud.add_event(
        session,
        participant_id=participant.id,
        kind=EventKind.PLAYBACK_REQUESTED,
        detail={"trial": position, "section": section},
    )
    return PlayOrder(
        token=participant.token,
        play_id=play_id,
        view=ViewState(
            layout=runtime.layouts[trial.block],
            arm_wxyz=motion.rest_before(section),
            camera=runtime.definition.camera_of(trial.block),
        ),
        arm_wxyz=motion.section_samples(section),
    )


def start_playback(hub: PlaybackHub, order: PlayOrder) -> None:
    """Hand a committed play to the player; a new section starts a new ranking."""
    hub.show_ranking(order.token, [])
    hub.play(order.token, play_id=order.play_id, view=order.view, arm_wxyz=order.arm_wxyz)


@dataclass(frozen=True)
class Stored:
    """A stored ranking or answer as the API returns it, and whether this request stored it."""

    fields: Mapping[str, Any]
    created: bool


def submit_ranking(
    session: Session,
    *,
    runtime: StudyRuntime,
    participant: Row,
    position: int,
    section: int,
    ranking: list[int],
    client_response_time_ms: int | None,
    idempotency_key: str | None = None,
) -> Stored:
    """Store the ranking of the current rank step.

    Resending the stored ranking (or the same idempotency key) returns it again; anything else
    for a step that is not the current one is a StepConflict.
    """
    trial = trial_at(session, participant.id, position)
    stored = crud.get_ranking(session, trial_id=trial.id, section=section)
    if stored is not None:
        return _already_stored(
            _ranking_fields(position, stored),
            same_body=stored.ranking == ranking,
            same_key=idempotency_key is not None and stored.idempotency_key == idempotency_key,
            what=f"ranking of trial {position}, section {section}",
        )
    _require_step(runtime, participant, Step(StepKind.RANK, position, section))
    check_ranking(runtime, trial.block, ranking, complete=True)
    now = utcnow()
    response_ms = _ms_since(participant.step_started_at, now)
    fields = {
        "trial": position,
        "section": section,
        "ranking": ranking,
        "submitted_at": now,
        "response_time_ms": response_ms,
    }
    crud.create_ranking(
        session,
        trial_id=trial.id,
        section=section,
        ranking=ranking,
        submitted_at=now,
        response_time_ms=response_ms,
        client_response_time_ms=client_response_time_ms,
        idempotency_key=idempotency_key,
    )
    advance(session, runtime=runtime, participant=participant, at=now)
    return Stored(fields, created=True)


def _already_stored(kept: dict[str, Any], *, same_body: bool, same_key: bool, what: str) -> Stored:
    """A step answered before: the same body again (a retry) gets the stored row; anything
    else is refused with it (SubmissionConflict), also under the same idempotency key."""
    if same_body:
        return Stored(kept, created=False)
    if same_key:
        raise SubmissionConflict(
            f"this idempotency key already stored another {what}; that one is kept and this "
            "one was not stored",
            stored=kept,
        )
    raise SubmissionConflict(f"the {what} was given already; it is kept", stored=kept)


def _ranking_fields(position: int, ranking: Row) -> dict[str, Any]:
    return {
        "trial": position,
        "section": ranking.section,
        "ranking": ranking.ranking,
        "submitted_at": ranking.submitted_at,
        "response_time_ms": ranking.response_time_ms,
    }


def check_ranking(
    runtime: StudyRuntime, block: str, ranking: Sequence[int | None], *, complete: bool
) -> None:
    """InvalidAnswer unless `ranking` ranks objects of this block's table, each once.

    `complete`: exactly `ranking_size` ids (a submission); else at most that many, with None
    for a rank left empty (a draft shown while the participant ranks).
    """
    size = runtime.definition.ranking_size
    ids = [object_id for object_id in ranking if object_id is not None]
    if complete and (len(ranking) != size or len(ids) != size):
        raise InvalidAnswer(f"a ranking lists exactly {size} object ids, got {len(ranking)}")
    if len(ranking) > size:
        raise InvalidAnswer(f"a ranking lists at most {size} object ids, got {len(ranking)}")
    if len(set(ids)) != len(ids):
        raise InvalidAnswer("each object may be ranked only once; the ranks must be distinct")
    known = {obj.id for obj in runtime.layouts[block].objects}
    unknown = sorted(set(ids) - known)
    if unknown:
        raise InvalidAnswer(f"unknown object ids {unknown}; this table has objects {sorted(known)}")


def validate_draft(
    session: Session, runtime: StudyRuntime, participant: Row, ranking: Sequence[int | None]
) -> None:
    """Check a partial ranking to show as badges in 3D while the participant ranks.

    None is a rank left empty: the ranks after it keep their numbers.
    """
    check_active(runtime, participant)
    step = current_step(runtime, participant.step_index)
    if step.kind != StepKind.RANK or step.trial is None:
        raise StepConflict(f"this participant is at step {describe_step(step)}, not ranking")
    trial = trial_at(session, participant.id, step.trial)
    check_ranking(runtime, trial.block, ranking, complete=False)


def submit_answer(
    session: Session,
    *,
    runtime: StudyRuntime,
    participant: Row,
    step_index: int,
    value: Mapping[str, Any],
    idempotency_key: str | None,
    client_response_time_ms: int | None,
) -> Stored:
    """Store the answer of a non-trial step (consent, check, instructions, question, ...)."""
    if not 0 <= step_index < len(runtime.steps):
        raise InvalidAnswer(f"step {step_index} does not exist")
    step = runtime.steps[step_index]
    stored = crud.get_answer(session, participant_id=participant.id, step_index=step_index)
    if stored is not None:
        try:
            same_body = stored.value == normalise_answer(runtime.definition, step, value)
        except InvalidAnswer:
            same_body = False
        return _already_stored(
            _answer_fields(stored),
            same_body=same_body,
            same_key=idempotency_key is not None and stored.idempotency_key == idempotency_key,
            what=f"answer to step {step_index} ({describe_step(step)})",
        )
    check_active(runtime, participant)
    if step_index != participant.step_index:
        raise StepConflict(
            f"this participant is at step {participant.step_index} "
            f"({describe_step(current_step(runtime, participant.step_index))}), "
            f"not step {step_index}"
        )
    if step.kind not in ANSWER_STEPS:
        raise InvalidAnswer(
            f"step {step_index} is a '{step.kind}' step: use the play or rankings endpoint"
        )
    normalised = normalise_answer(runtime.definition, step, value)
    now = utcnow()
    response_ms = _ms_since(participant.step_started_at, now)
    fields = {
        "step": step_index,
        "kind": step.kind,
        "value": normalised,
        "submitted_at": now,
        "response_time_ms": response_ms,
    }
    crud.create_answer(
        session,
        participant_id=participant.id,
        step_index=step_index,
        kind=step.kind,
        item=step.item,
        value=normalised,
        submitted_at=now,
        response_time_ms=response_ms,
        client_response_time_ms=client_response_time_ms,
        idempotency_key=idempotency_key,
    )
    if step.kind == StepKind.CONSENT and not normalised["agree"]:
        crud.set_participant_status(
            session,
            participant_id=participant.id,
            status=ParticipantStatus.DECLINED,
            completed_at=now,
        )
        crud.add_event(session, participant_id=participant.id, kind=EventKind.DECLINED)
    else:
        advance(session, runtime=runtime, participant=participant, at=now)
    return Stored(fields, created=True)


def _answer_fields(answer: Row) -> dict[str, Any]:
    return {
        "step": answer.step_index,
        "kind": answer.kind,
        "value": answer.value,
        "submitted_at": answer.submitted_at,
        "response_time_ms": answer.response_time_ms,
    }
