"""Where a participant is, in words an experimenter reads at a glance."""

from __future__ import annotations

from collections.abc import Sequence

from app.study.flow import Step
from app.vocabulary import ParticipantStatus, StepKind

FIXED_STEP_WORDS = {
    StepKind.CONSENT: "consent",
    StepKind.CHECK: "browser check",
    StepKind.INSTRUCTIONS: "instructions",
    StepKind.DEMOGRAPHICS: "demographics",
    StepKind.DONE: "completion page",
}


def step_words(step: Step, *, n_practice: int, n_trials: int) -> str:
    """E.g. "motion 12 of 30 · section 2", "practice · ranking 1", "question 'open'"."""
    if step.kind in FIXED_STEP_WORDS:
        return FIXED_STEP_WORDS[step.kind]
    if step.kind == StepKind.QUESTION:
        return f"question '{step.item}'"
    assert step.trial is not None and step.section is not None
    action = "section" if step.kind == StepKind.PLAY else "ranking after section"
    if step.trial < n_practice:
        return f"practice · {action} {step.section}"
    return f"motion {step.trial - n_practice + 1} of {n_trials} · {action} {step.section}"


def stage_words(step: Step, *, n_practice: int, n_trials: int) -> str:
    """The stage a step belongs to: like `step_words`, but a trial's steps are one stage."""
    if step.trial is None:
        return step_words(step, n_practice=n_practice, n_trials=n_trials)
    if step.trial < n_practice:
        return "practice"
    return f"motion {step.trial - n_practice + 1} of {n_trials}"


def progress_words(
    steps: Sequence[Step], step_index: int, status: str, *, n_practice: int, n_trials: int
) -> str:
    """The participant's current step in words, or how their participation ended."""
    if status == ParticipantStatus.DECLINED:
        return "declined consent"
    if status == ParticipantStatus.COMPLETED:
        return "completed"
    step = steps[min(step_index, len(steps) - 1)]
    return step_words(step, n_practice=n_practice, n_trials=n_trials)
