"""What the participant page shows of each step that depends on the study alone.

Texts, questions and each layout's objects are built once per step (``StepPages``, at start-up
in the study runtime), so the page's frequent polls only look them up.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from app.schemas import ObjectOut
from app.study.definition import PREFER_NOT_TO_SAY, QuestionDef, StudyDefinition
from app.study.flow import Step
from app.vocabulary import StepKind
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
