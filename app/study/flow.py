"""The participant's step sequence as data: one page (or pause of the 3D view) per step.

consent -> check (WebGL and window size) -> instructions -> for every trial, play each section
and rank after the sections the definition names -> one page per question -> the demographics
page -> done. A participant's progress is an index into this sequence.
"""

from __future__ import annotations

from dataclasses import dataclass

from app.study.definition import StudyDefinition
from app.vocabulary import StepKind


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
        if self.kind not in tuple(StepKind):
            kinds = ", ".join(StepKind)
            raise ValueError(f"unknown step kind {self.kind!r}; kinds: {kinds}")
        object.__setattr__(self, "kind", StepKind(self.kind))  # a bare string becomes the kind


def build_steps(definition: StudyDefinition) -> tuple[Step, ...]:
    """The definition's whole step sequence, from consent to done."""
    steps = [Step(StepKind.CONSENT), Step(StepKind.CHECK), Step(StepKind.INSTRUCTIONS)]
    for trial in range(definition.n_trials):
        for section in range(1, definition.n_sections + 1):
            steps.append(Step(StepKind.PLAY, trial, section))
            if section in definition.rank_after_sections:
                steps.append(Step(StepKind.RANK, trial, section))
    steps.extend(Step(StepKind.QUESTION, item=question.id) for question in definition.questions)
    if definition.demographics:  # no empty page when a study asks nothing about the person
        steps.append(Step(StepKind.DEMOGRAPHICS))
    steps.append(Step(StepKind.DONE))
    return tuple(steps)
