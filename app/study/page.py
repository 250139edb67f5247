"""The participant page's payload: everything it needs to render the current step.

The page polls this several times a second during a motion, so it is the server's hottest
path: everything that depends only on the study (texts, questions, each layout's objects) is
built once per step (`StepPages`), and a request reads at most two rows, without row locks.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from sqlalchemy import and_, bindparam, select
from sqlalchemy.orm import Session

from app.models import Participant, SectionPlay, Trial
from app.schemas import ObjectOut, ParticipantState, ProgressOut, StepOut, TrialOut
from app.study.definition import PREFER_NOT_TO_SAY, QuestionDef, StudyDefinition
from app.study.flow import Step
from app.vocabulary import ParticipantStatus, PlaybackState, StepKind
from planners import Layout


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
        # A choice whose last option opens a text field, sent as `text_id`.
        "other_option": question.other_option,
        "text_id": question.text_id,
    }


def _completion(template: str | None, code: str) -> dict[str, Any]:
    return {"code": code, "redirect_url": template.replace("{code}", code) if template else None}


def questions_of(definition: StudyDefinition, step: Step) -> tuple[QuestionDef, ...]:
    """The questions one page asks: all demographics, or the one question of a question step."""
    if step.kind == StepKind.DEMOGRAPHICS:
        return definition.demographics
    return tuple(q for q in definition.questions if q.id == step.item)


def step_page(definition: StudyDefinition, step: Step) -> dict[str, Any] | None:
    """Texts and questions of a step (None for play and rank steps)."""
    if step.kind == StepKind.CONSENT:
        consent = definition.consent
        return {
            "text": consent.text,
            "agree_label": consent.agree_label,
            "decline_label": consent.decline_label,
        }
    if step.kind == StepKind.CHECK:
        viewer = definition.viewer
        return {"min_width": viewer.min_screen_width, "min_height": viewer.min_screen_height}
    if step.kind == StepKind.INSTRUCTIONS:
        return {"text": definition.instructions}
    if step.kind in (StepKind.QUESTION, StepKind.DEMOGRAPHICS):
        demographics = step.kind == StepKind.DEMOGRAPHICS
        return {
            "questions": [
                _question_out(q, prefer_not_to_say=demographics)
                for q in questions_of(definition, step)
            ]
        }
    if step.kind == StepKind.DONE:
        return _completion(definition.completion.redirect_url, definition.completion.code)
    if step.kind == StepKind.PLAY and step.section is not None:
        # The page says so when a section replays the motion from the home pose.
        return {"from_start": definition.plays_from_start(step.section)}
    return None


@dataclass(frozen=True)
class StepPages:
    """What the payload takes from the study alone, built once."""

    title: str
    pages: tuple[dict[str, Any] | None, ...]  # by step index
    declined: dict[str, Any]
    objects: Mapping[str, tuple[ObjectOut, ...]]  # by block name
    n_practice: int
    n_trials: int  # analysed trials, practice excluded
    n_sections: int
    ranking_size: int


def build_step_pages(
    definition: StudyDefinition, steps: Sequence[Step], layouts: Mapping[str, Layout]
) -> StepPages:
    """The study's pages and objects for `participant_state`."""
    n_practice = 0 if definition.practice is None else 1  # always the first trial
    completion = definition.completion
    return StepPages(
        title=definition.title,
        pages=tuple(step_page(definition, step) for step in steps),
        declined=_completion(completion.decline_redirect_url, completion.decline_code),
        objects={
            block: tuple(
                ObjectOut(id=obj.id, label=obj.label, name=obj.name, color=obj.color)
                for obj in layout.objects
            )
            for block, layout in layouts.items()
        },
        n_practice=n_practice,
        n_trials=definition.n_trials - n_practice,
        n_sections=definition.n_sections,
        ranking_size=definition.ranking_size,
    )


def played_elsewhere(play_process: str | None, process: str | None) -> bool:
    """Whether a play is another server process's (a process knows only its own players).

    With `process` None (one process, or tests), every play is this process's."""
    return process is not None and play_process != process


# Built once: a statement built per request costs more than running it (polls are frequent).
_STEP_OF = select(Participant.step_index, Participant.status, Participant.id).where(
    Participant.token == bindparam("token")
)
_TRIAL_AND_PLAY = (
    select(
        Trial.block, Trial.is_practice, SectionPlay.id, SectionPlay.started_at, SectionPlay.process
    )
    .outerjoin(
        SectionPlay,
        and_(SectionPlay.trial_id == Trial.id, SectionPlay.section == bindparam("section")),
    )
    .where(
        Trial.participant_id == bindparam("participant_id"), Trial.position == bindparam("position")
    )
)


def participant_state(
    session: Session,
    *,
    steps: Sequence[Step],
    pages: StepPages,
    token: str,
    viewers: int,
    picks: Sequence[tuple[int, int]] = (),
    process: str | None = None,
) -> ParticipantState | None:
    """The payload of the participant with this token, or None if there is none.

    `process` is this server process: a section another one was playing shows as idle here,
    so the page offers Play again and `steps.request_play` takes it over."""
    connection = session.connection()  # Core rows: no ORM objects on the hottest path
    row = connection.execute(_STEP_OF, {"token": token}).one_or_none()
    if row is None:
        return None
    step_index, status, participant_id = row
    index = min(step_index, len(steps) - 1)
    step = steps[index]
    declined = status == ParticipantStatus.DECLINED
    trial_info = None
    playback = PlaybackState.IDLE
    if step.trial is not None and step.section is not None:
        trial = connection.execute(
            _TRIAL_AND_PLAY,
            {"section": step.section, "participant_id": participant_id, "position": step.trial},
        ).one()
        block, is_practice, play_id, started_at, play_process = trial
        trial_info = TrialOut(
            position=step.trial,
            is_practice=is_practice,
            number=step.trial - pages.n_practice + 1,
            objects=list(pages.objects[block]),
        )
        if (
            step.kind == StepKind.PLAY
            and play_id is not None
            and not played_elsewhere(play_process, process)
        ):
            playback = (
                PlaybackState.PLAYING
                if started_at is not None
                else PlaybackState.WAITING_FOR_VIEWER
            )
    total = len(steps) - 1
    return ParticipantState(
        token=token,
        title=pages.title,
        status=status,
        step=StepOut(
            index=step_index,
            kind=StepKind.DECLINED if declined else step.kind,
            trial=step.trial,
            section=step.section,
            item=step.item,
        ),
        progress=ProgressOut(done=min(step_index, total), total=total),
        n_trials=pages.n_trials,
        n_sections=pages.n_sections,
        ranking_size=pages.ranking_size,
        trial=trial_info,
        page=pages.declined if declined else pages.pages[index],
        playback=playback,
        viewers=viewers,
        picks=[list(p) for p in picks] if step.kind == StepKind.RANK else [],
        completed=status == ParticipantStatus.COMPLETED,
    )
