"""The participant's step sequence as data: play and rank steps for each trial, then done."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

StepKind = Literal["play", "rank", "done"]


@dataclass(frozen=True)
class Step:
    """One thing the participant does next; `trial` is the trial position, sections count from 1."""

    kind: StepKind
    trial: int | None = None
    section: int | None = None


def build_steps(*, n_trials: int, n_sections: int, rank_after: tuple[int, ...]) -> tuple[Step, ...]:
    """For each trial: play section 1, rank, play section 2, rank, ..., play the last; then done."""
    if n_trials < 1:
        raise ValueError("n_trials must be at least 1")
    if n_sections < 1:
        raise ValueError("n_sections must be at least 1")
    steps: list[Step] = []
    for trial in range(n_trials):
        for section in range(1, n_sections + 1):
            steps.append(Step("play", trial, section))
            if section in rank_after:
                steps.append(Step("rank", trial, section))
    steps.append(Step("done"))
    return tuple(steps)
