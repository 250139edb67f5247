"""Answers to the non-trial steps: what each step accepts, normalised as it is stored.

Every message is written for the participant: the page shows it beside the question.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from app.study.definition import (
    OTHER_TEXT_MAX_LENGTH,
    PREFER_NOT_TO_SAY,
    QUESTION_KINDS,
    QuestionDef,
    StudyDefinition,
)
from app.study.errors import InvalidAnswer
from app.study.flow import Step
from app.study.step_pages import questions_of
from app.vocabulary import StepKind

# The step kinds answered through POST /answers (play and rank have their own endpoints).
ANSWER_STEPS = frozenset(
    {
        StepKind.CONSENT,
        StepKind.CHECK,
        StepKind.INSTRUCTIONS,
        StepKind.QUESTION,
        StepKind.DEMOGRAPHICS,
    }
)
MAX_SCREEN_PX = 100_000  # a window size beyond any screen is not a measurement
# The fields each fixed step sends; question pages send one field per question id.
ANSWER_KEYS = {
    StepKind.CONSENT: {"agree"},
    StepKind.CHECK: {"webgl", "width", "height", "software_gl"},  # software_gl: optional
    StepKind.INSTRUCTIONS: set(),
}


def validate_answer(
    question: QuestionDef, value: Any, *, allow_prefer_not_to_say: bool = True
) -> str | float | None:
    """The answer normalised (stripped text, float, option, None) or a participant-readable error.

    ``PREFER_NOT_TO_SAY`` is accepted for every item unless ``allow_prefer_not_to_say`` is False
    (the participant page offers it on demographics items only).
    """
    if question.kind not in QUESTION_KINDS:
        raise ValueError(f"unknown question kind {question.kind!r}")
    if isinstance(value, str):
        value = value.strip()
        if allow_prefer_not_to_say and value == PREFER_NOT_TO_SAY:
            return PREFER_NOT_TO_SAY
    if value is None or value == "":
        if question.required:
            raise ValueError("please answer this question")
        return None
    if question.kind == "text":
        if not isinstance(value, str):
            raise ValueError("please answer in words")
        if len(value) > question.max_length:
            raise ValueError(
                f"please shorten your answer to at most {question.max_length} characters "
                f"(it has {len(value)})"
            )
        return value
    if question.kind == "number":
        number = _as_number(value)
        if number is None:
            raise ValueError("please enter a number")
        low, high = question.min, question.max
        if (low is not None and number < low) or (high is not None and number > high):
            raise ValueError(f"please enter a number {_range_text(low, high)}")
        return number
    if not isinstance(value, str) or value not in question.options:
        raise ValueError("please choose one of the options")
    return value


def _as_number(value: Any) -> float | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, int | float):
        number = float(value)
    elif isinstance(value, str):
        try:
            number = float(value)
        except ValueError:
            return None
    else:
        return None
    return number if math.isfinite(number) else None


def _range_text(low: float | None, high: float | None) -> str:
    if low is not None and high is not None:
        return f"between {low:g} and {high:g}"
    if low is not None:
        return f"of at least {low:g}"
    return f"of at most {high:g}"


def normalise_answer(
    definition: StudyDefinition, step: Step, value: Mapping[str, Any]
) -> dict[str, Any]:
    """The answer of a non-trial step as stored, or InvalidAnswer with a readable reason."""
    allowed = ANSWER_KEYS.get(step.kind)
    if allowed is not None and set(value) - allowed:
        raise InvalidAnswer(
            f"unexpected fields {sorted(set(value) - allowed)} for a '{step.kind}' step"
        )
    if step.kind == StepKind.CONSENT:
        agree = value.get("agree")
        if not isinstance(agree, bool):
            raise InvalidAnswer("consent needs {'agree': true} or {'agree': false}")
        return {"agree": agree}
    if step.kind == StepKind.CHECK:
        webgl, width, height = value.get("webgl"), value.get("width"), value.get("height")
        if not isinstance(webgl, bool) or not all(
            isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= MAX_SCREEN_PX
            for v in (width, height)
        ):
            raise InvalidAnswer("the check sends {'webgl': bool, 'width': int, 'height': int}")
        viewer = definition.viewer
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
        checked: dict[str, Any] = {"webgl": webgl, "width": width, "height": height}
        if "software_gl" in value:  # the browser draws WebGL on the CPU (no multisampling)
            if not isinstance(value["software_gl"], bool):
                raise InvalidAnswer("the check's 'software_gl' must be true or false")
            checked["software_gl"] = value["software_gl"]
        return checked
    if step.kind == StepKind.INSTRUCTIONS:
        return {}
    answers: dict[str, Any] = {}
    questions = questions_of(definition, step)
    known = {q.id for q in questions} | {q.text_id for q in questions if q.text_id}
    unknown = sorted(set(value) - known)
    if unknown:
        raise InvalidAnswer(f"unknown question ids {unknown}")
    for question in questions:
        try:
            answers[question.id] = validate_answer(
                question,
                value.get(question.id),
                allow_prefer_not_to_say=step.kind == StepKind.DEMOGRAPHICS,
            )
            if question.text_id is not None:
                answers[question.text_id] = other_text(
                    question, answers[question.id], value.get(question.text_id)
                )
        except ValueError as exc:
            raise InvalidAnswer(f"{question.prompt}: {exc}") from exc
    return answers


def other_text(question: QuestionDef, chosen: Any, text: Any) -> str | None:
    """The text given with a choice's other option (stripped; None when none was given)."""
    if text is None or (isinstance(text, str) and not text.strip()):
        return None
    if not isinstance(text, str):
        raise ValueError("please describe it in words")
    if chosen != question.other_option:
        raise ValueError(f"the text is for the option {question.other_option!r} only")
    text = text.strip()
    if len(text) > OTHER_TEXT_MAX_LENGTH:
        raise ValueError(
            f"please shorten your description to at most {OTHER_TEXT_MAX_LENGTH} characters"
        )
    return text
