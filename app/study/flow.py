"""The participant's step sequence as data: one page (or pause of the 3D view) per step.

consent -> check (WebGL and window size) -> instructions -> for every trial, play each section
and rank after the sections the definition names -> one page per question -> the demographics
page -> done. A participant's progress is an index into this sequence.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

from app.study.definition import StudyDefinition

StepKind = Literal[
    "consent", "check", "instructions", "play", "rank", "question", "demographics", "done"
]
STEP_KINDS: tuple[str, ...] = get_args(StepKind)


@dataclass(frozen=True)
class Step:
    """One thing the participant does next.

    ``trial`` is the trial position (0 = the practice trial when there is one) and ``section``
    counts from 1, both for "play" and "rank" only; ``item`` is the question id of "question".
    """

    kind: StepKind
    trial: int | None = None
    section: int | None = None
    item: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in STEP_KINDS:
            raise ValueError(f"unknown step kind {self.kind!r}; kinds: {', '.join(STEP_KINDS)}")


def build_steps(definition: StudyDefinition) -> tuple[Step, ...]:
    """The definition's whole step sequence, from consent to done."""
    steps = [Step("consent"), Step("check"), Step("instructions")]
    for trial in range(definition.n_trials):
        for section in range(1, definition.n_sections + 1):
            steps.append(Step("play", trial, section))
            if section in definition.rank_after_sections:
                steps.append(Step("rank", trial, section))
    steps.extend(Step("question", item=question.id) for question in definition.questions)
    if definition.demographics:  # no empty page when a study asks nothing about the person
        steps.append(Step("demographics"))
    steps.append(Step("done"))
    return tuple(steps)
