"""The participant's flow on the server: enrol, then every step in the order of the definition.

Routes stay thin and call these. Every check happens before anything is written, and each
function runs in the caller's single transaction, so a rejected request stores nothing. A
retried submission (same idempotency key, or the same answer again) returns what was stored.
"""

from __future__ import annotations

import secrets
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session, sessionmaker

from app import crud
from app.core.db import session_scope
from app.models import Answer, Participant, Ranking, SectionPlay, Trial, utcnow
from app.study.assignment import assign_schedule
from app.study.definition import PREFER_NOT_TO_SAY, QuestionDef, validate_answer
from app.study.flow import Step
from app.study.runtime import StudyRuntime
from app.viewer.hub import PlaybackHub, ViewState

TOKEN_BYTES = 24  # 192 bits: unguessable participant links
SEED_MAX = 2**31 - 1
# Link parameters that identify a person across visits (first one present wins).
EXTERNAL_ID_PARAMS = ("PROLIFIC_PID", "participant_label")
PILOT_PARAM = "pilot"
TRUE_WORDS = frozenset({"1", "true", "yes"})
ANSWER_STEPS = frozenset({"consent", "check", "instructions", "question", "demographics"})
STATUS_DECLINED, STATUS_COMPLETED = "declined", "completed"


class StepConflict(Exception):
    """The request is valid but not what the participant's current step allows (HTTP 409)."""


class InvalidAnswer(Exception):
    """The answer itself is malformed for this step (HTTP 422)."""


def new_token() -> str:
    """An unguessable URL-safe participant token."""
    return secrets.token_urlsafe(TOKEN_BYTES)


def external_id_of(url_params: Mapping[str, str]) -> str | None:
    """The recruitment platform's id of the person, if the link carries one."""
    for name in EXTERNAL_ID_PARAMS:
        value = url_params.get(name, "").strip()
        if value:
            return f"{name}:{value}"
    return None


def kind_of(url_params: Mapping[str, str]) -> str:
    """ "pilot" when the link says so, else "live" ("simulated" is set by the simulator)."""
    return "pilot" if url_params.get(PILOT_PARAM, "").lower() in TRUE_WORDS else "live"


def enrol(
    session: Session,
    *,
    runtime: StudyRuntime,
    url_params: dict[str, str],
    user_agent: str | None,
    kind: str | None = None,
) -> tuple[Participant, bool]:
    """Create a participant with a fresh seed and their complete schedule; (participant, created).

    A link whose external id (PROLIFIC_PID, participant_label) already enrolled resumes that
    participant instead.
    """
    external_id = external_id_of(url_params)
    if external_id is not None:
        existing = crud.get_participant_by_external_id(session, external_id=external_id)
        if existing is not None:
            crud.add_event(session, participant_id=existing.id, kind="resumed_by_link")
            return existing, False
    kind = kind or kind_of(url_params)
    seed = secrets.randbelow(SEED_MAX)
    completed = crud.completed_block_orders(session, kind=kind)
    schedule = assign_schedule(runtime.definition, seed, completed)
    try:
        with session.begin_nested():  # a concurrent enrolment of the same id wins the race
            participant = crud.create_participant(
                session,
                token=new_token(),
                seed=seed,
                study_hash=runtime.definition.hash,
                schedule=schedule.trials,
                block_order=list(schedule.block_order),
                kind=kind,
                external_id=external_id,
                url_params=url_params,
                user_agent=user_agent,
            )
    except IntegrityError:
        existing = crud.get_participant_by_external_id(session, external_id=external_id or "")
        if existing is None:
            raise
        return existing, False
    crud.add_event(
        session,
        participant_id=participant.id,
        kind="enrolled",
        detail={"seed": seed, "block_order": list(schedule.block_order), "kind": kind},
    )
    return participant, True


def current_step(runtime: StudyRuntime, participant: Participant) -> Step:
    """The step the participant is on."""
    return runtime.steps[min(participant.step_index, len(runtime.steps) - 1)]


def _check_active(runtime: StudyRuntime, participant: Participant) -> None:
    if participant.status == STATUS_DECLINED:
        raise StepConflict("this participant declined to take part; the study has ended")
    if participant.study_hash != runtime.definition.hash:
        raise StepConflict(
            "the study definition changed after this participant enrolled; "
            "please contact the experimenter"
        )


def _describe(step: Step) -> str:
    if step.kind == "done":
        return "'done' (the study is complete)"
    if step.kind in ("play", "rank"):
        return f"'{step.kind}' of trial {step.trial}, section {step.section}"
    return f"'{step.kind}'" + (f" ({step.item})" if step.item else "")


def _require_step(runtime: StudyRuntime, participant: Participant, wanted: Step) -> None:
    _check_active(runtime, participant)
    step = current_step(runtime, participant)
    if step != wanted:
        raise StepConflict(
            f"this participant is at step {_describe(step)}, not {_describe(wanted)}"
        )


def _trial(participant: Participant, position: int) -> Trial:
    if not 0 <= position < len(participant.trials):
        raise InvalidAnswer(f"trial {position} does not exist for this participant")
    return participant.trials[position]


def view_for(runtime: StudyRuntime, participant: Participant) -> ViewState:
    """What the participant's 3D view shows at rest for their current step."""
    step_index = min(participant.step_index, len(runtime.steps) - 1)
    # The table of the trial at hand, else of the last trial before this step, else the first.
    position, section, after = 0, 1, False
    for index in range(step_index, -1, -1):
        step = runtime.steps[index]
        if step.trial is not None and step.section is not None:
            position, section = step.trial, step.section
            after = index < step_index or step.kind == "rank"
            break
    trial = participant.trials[position]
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
    hub.show_ranking(participant.token, [])  # a new section starts a new ranking
    hub.play(
        participant.token,
        play_id=play.id,
        view=ViewState(layout=runtime.layouts[row.setup], arm_wxyz=motion.rest_before(section)),
        arm_wxyz=motion.section_samples(section),
    )
    return play


def _ms_since(start: datetime, now: datetime) -> int:
    return max(0, round((now - start).total_seconds() * 1000))


def submit_ranking(
    session: Session,
    *,
    runtime: StudyRuntime,
    participant: Participant,
    trial: int,
    section: int,
    ranking: list[int],
    client_response_time_ms: int | None,
    idempotency_key: str | None = None,
) -> tuple[Ranking, bool]:
    """Store the ranking of the current rank step; returns (row, created).

    Resending the stored ranking (or the same idempotency key) returns it again; anything else
    for a step that is not the current one is a StepConflict.
    """
    row = _trial(participant, trial)
    stored = crud.get_ranking(session, trial_id=row.id, section=section)
    if stored is not None:
        same_key = idempotency_key is not None and stored.idempotency_key == idempotency_key
        if same_key or stored.ranking == ranking:
            return stored, False
        raise StepConflict(f"trial {trial}, section {section} was already ranked")
    _require_step(runtime, participant, Step("rank", trial, section))
    _validate_ranking(runtime, row, ranking)
    now = utcnow()
    stored = crud.create_ranking(
        session,
        trial_id=row.id,
        section=section,
        ranking=ranking,
        submitted_at=now,
        response_time_ms=_ms_since(participant.step_started_at, now),
        client_response_time_ms=client_response_time_ms,
        idempotency_key=idempotency_key,
    )
    _advance(session, runtime=runtime, participant=participant, at=now)
    return stored, True


def _validate_ranking(runtime: StudyRuntime, trial: Trial, ranking: list[int]) -> None:
    size = runtime.definition.ranking_size
    if len(ranking) != size:
        raise InvalidAnswer(f"a ranking lists exactly {size} object ids, got {len(ranking)}")
    if len(set(ranking)) != len(ranking):
        raise InvalidAnswer("each object may be ranked only once; the ranks must be distinct")
    known = {obj.id for obj in runtime.layouts[trial.setup].objects}
    unknown = sorted(set(ranking) - known)
    if unknown:
        raise InvalidAnswer(f"unknown object ids {unknown}; this table has objects {sorted(known)}")


def validate_draft(runtime: StudyRuntime, participant: Participant, ranking: list[int]) -> None:
    """Check a partial ranking to show as badges in 3D while the participant ranks."""
    _check_active(runtime, participant)
    step = current_step(runtime, participant)
    if step.kind != "rank" or step.trial is None:
        raise StepConflict(f"this participant is at step {_describe(step)}, not ranking")
    if len(ranking) > runtime.definition.ranking_size or len(set(ranking)) != len(ranking):
        raise InvalidAnswer("a draft lists distinct object ids, at most one per rank")
    trial = participant.trials[step.trial]
    known = {obj.id for obj in runtime.layouts[trial.setup].objects}
    if set(ranking) - known:
        raise InvalidAnswer(f"unknown object ids {sorted(set(ranking) - known)}")


def _questions(runtime: StudyRuntime, step: Step) -> tuple[QuestionDef, ...]:
    if step.kind == "demographics":
        return runtime.definition.demographics
    return tuple(q for q in runtime.definition.questions if q.id == step.item)


ANSWER_KEYS = {"consent": {"agree"}, "check": {"webgl", "width", "height"}, "instructions": set()}


def _normalise_answer(runtime: StudyRuntime, step: Step, value: Mapping[str, Any]) -> dict:
    allowed = ANSWER_KEYS.get(step.kind)
    if allowed is not None and set(value) - allowed:
        raise InvalidAnswer(
            f"unexpected fields {sorted(set(value) - allowed)} for a '{step.kind}' step"
        )
    if step.kind == "consent":
        agree = value.get("agree")
        if not isinstance(agree, bool):
            raise InvalidAnswer("consent needs {'agree': true} or {'agree': false}")
        return {"agree": agree}
    if step.kind == "check":
        webgl, width, height = value.get("webgl"), value.get("width"), value.get("height")
        if not isinstance(webgl, bool) or not all(
            isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in (width, height)
        ):
            raise InvalidAnswer("the check sends {'webgl': bool, 'width': int, 'height': int}")
        viewer = runtime.definition.viewer
        if not webgl:
            raise InvalidAnswer(
                "this study needs a browser with WebGL (3D graphics) turned on; please open the "
                "link in a current Chrome, Firefox, Edge or Safari on a computer"
            )
        assert isinstance(width, int) and isinstance(height, int)
        if width < viewer.min_screen_width or height < viewer.min_screen_height:
            raise InvalidAnswer(
                f"the browser window is {width} x {height} pixels; this study needs at least "
                f"{viewer.min_screen_width} x {viewer.min_screen_height}: please enlarge the "
                "window (or use a computer instead of a phone) and try again"
            )
        return {"webgl": webgl, "width": width, "height": height}
    if step.kind == "instructions":
        return {}
    answers: dict[str, Any] = {}
    questions = _questions(runtime, step)
    unknown = sorted(set(value) - {q.id for q in questions})
    if unknown:
        raise InvalidAnswer(f"unknown question ids {unknown}")
    for question in questions:
        try:
            answers[question.id] = validate_answer(
                question,
                value.get(question.id),
                allow_prefer_not_to_say=step.kind == "demographics",
            )
        except ValueError as exc:
            raise InvalidAnswer(f"{question.prompt}: {exc}") from exc
    return answers


def submit_answer(
    session: Session,
    *,
    runtime: StudyRuntime,
    participant: Participant,
    step_index: int,
    value: Mapping[str, Any],
    idempotency_key: str | None,
    client_response_time_ms: int | None,
) -> tuple[Answer, bool]:
    """Store the answer of a non-trial step (consent, check, instructions, question, ...)."""
    if not 0 <= step_index < len(runtime.steps):
        raise InvalidAnswer(f"step {step_index} does not exist")
    step = runtime.steps[step_index]
    stored = crud.get_answer(session, participant_id=participant.id, step_index=step_index)
    if stored is not None:
        same_key = idempotency_key is not None and stored.idempotency_key == idempotency_key
        if same_key:
            return stored, False
        try:
            if stored.value == _normalise_answer(runtime, step, value):
                return stored, False
        except InvalidAnswer:
            pass
        raise StepConflict(f"step {step_index} ({_describe(step)}) was already answered")
    _check_active(runtime, participant)
    if step_index != participant.step_index:
        raise StepConflict(
            f"this participant is at step {participant.step_index} "
            f"({_describe(current_step(runtime, participant))}), not step {step_index}"
        )
    if step.kind not in ANSWER_STEPS:
        raise InvalidAnswer(
            f"step {step_index} is a '{step.kind}' step: use the play or rankings endpoint"
        )
    normalised = _normalise_answer(runtime, step, value)
    now = utcnow()
    answer = crud.create_answer(
        session,
        participant_id=participant.id,
        step_index=step_index,
        kind=step.kind,
        item=step.item,
        value=normalised,
        submitted_at=now,
        response_time_ms=_ms_since(participant.step_started_at, now),
        client_response_time_ms=client_response_time_ms,
        idempotency_key=idempotency_key,
    )
    if step.kind == "consent" and not normalised["agree"]:
        participant.status = STATUS_DECLINED
        participant.completed_at = now
        crud.add_event(session, participant_id=participant.id, kind="declined")
    else:
        _advance(session, runtime=runtime, participant=participant, at=now)
    return answer, True


def _advance(
    session: Session, *, runtime: StudyRuntime, participant: Participant, at: datetime
) -> None:
    participant.step_index = min(participant.step_index + 1, len(runtime.steps) - 1)
    participant.step_started_at = at
    if runtime.steps[participant.step_index].kind == "done" and participant.completed_at is None:
        participant.completed_at = at
        participant.status = STATUS_COMPLETED
        crud.add_event(session, participant_id=participant.id, kind="completed")


@dataclass
class PlaybackRecorder:
    """Stores the player's milestones (called on the hub's callback thread)."""

    factory: sessionmaker[Session]
    runtime: StudyRuntime
    hub: PlaybackHub | None = None  # set once the hub exists; shows the next trial's table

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
                upcoming = current_step(self.runtime, participant)
                if self.hub is not None and upcoming.kind == "play" and upcoming.section == 1:
                    # The reach is over: set the next table and the home pose now, not when the
                    # participant presses Play (which would make the arm jump at the start).
                    self.hub.show(token, view_for(self.runtime, participant))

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


def _question_out(question: QuestionDef, *, prefer_not_to_say: bool) -> dict[str, Any]:
    options = list(question.options)
    if prefer_not_to_say:
        options.append(PREFER_NOT_TO_SAY)
    return {
        "id": question.id,
        "kind": question.kind,
        "prompt": question.prompt,
        "required": question.required,
        "options": options,
        "min": question.min,
        "max": question.max,
        "max_length": question.max_length,
        "prefer_not_to_say": prefer_not_to_say,
    }


def _completion_url(template: str | None, code: str) -> str | None:
    return template.replace("{code}", code) if template else None


def _page(runtime: StudyRuntime, participant: Participant, step: Step) -> dict[str, Any] | None:
    definition = runtime.definition
    if participant.status == STATUS_DECLINED:
        code = definition.completion.decline_code
        return {
            "code": code,
            "redirect_url": _completion_url(definition.completion.decline_redirect_url, code),
        }
    if step.kind == "consent":
        consent = definition.consent
        return {
            "text": consent.text,
            "agree_label": consent.agree_label,
            "decline_label": consent.decline_label,
        }
    if step.kind == "check":
        viewer = definition.viewer
        return {"min_width": viewer.min_screen_width, "min_height": viewer.min_screen_height}
    if step.kind == "instructions":
        return {"text": definition.instructions}
    if step.kind in ("question", "demographics"):
        demographics = step.kind == "demographics"
        return {
            "questions": [
                _question_out(q, prefer_not_to_say=demographics) for q in _questions(runtime, step)
            ]
        }
    if step.kind == "done":
        code = definition.completion.code
        return {
            "code": code,
            "redirect_url": _completion_url(definition.completion.redirect_url, code),
        }
    return None


def participant_state(
    session: Session,
    *,
    runtime: StudyRuntime,
    hub: PlaybackHub,
    participant: Participant,
    picks: list[tuple[int, int]] | None = None,
) -> dict[str, Any]:
    """Everything the participant page needs to render the current step."""
    step = current_step(runtime, participant)
    trial_info = None
    playback = "idle"
    n_practice = sum(1 for t in participant.trials if t.is_practice)
    if step.trial is not None and step.section is not None:
        row = participant.trials[step.trial]
        layout = runtime.layouts[row.setup]
        trial_info = {
            "position": row.position,
            "is_practice": row.is_practice,
            "number": row.position - n_practice + 1,
            "objects": [
                {"id": obj.id, "label": obj.label, "name": obj.name, "color": obj.color}
                for obj in layout.objects
            ],
        }
        if step.kind == "play":
            play = crud.get_play(session, trial_id=row.id, section=step.section)
            if play is not None:
                playback = "playing" if play.started_at is not None else "waiting_for_viewer"
    total = len(runtime.steps) - 1
    return {
        "token": participant.token,
        "title": runtime.definition.title,
        "status": participant.status,
        "step": {
            "index": participant.step_index,
            "kind": "declined" if participant.status == STATUS_DECLINED else step.kind,
            "trial": step.trial,
            "section": step.section,
            "item": step.item,
        },
        "progress": {"done": min(participant.step_index, total), "total": total},
        "n_trials": len(participant.trials) - n_practice,
        "n_sections": runtime.definition.n_sections,
        "ranking_size": runtime.definition.ranking_size,
        "trial": trial_info,
        "page": _page(runtime, participant, step),
        "playback": playback,
        "viewers": hub.viewer_count(participant.token),
        "picks": [list(p) for p in (picks or [])] if step.kind == "rank" else [],
        "completed": participant.status == STATUS_COMPLETED,
    }
