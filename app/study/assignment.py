"""Assignment: the one pure function that turns (design, seed) into a participant's schedule."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from app.study.design import StudyDesign


@dataclass(frozen=True)
class TrialSpec:
    """One scheduled motion: which table, which object the robot reaches for, which planner."""

    position: int
    setup: str
    target_id: int
    planner: str


def assign_schedule(design: StudyDesign, seed: int) -> tuple[TrialSpec, ...]:
    """Schedule of `design.trials_per_participant` trials drawn from all (setup, target, planner).

    The same seed always yields the same schedule. Combinations are drawn without
    replacement in a seeded random order, so a participant never sees one twice.
    """
    if seed < 0:
        raise ValueError("seed must be non-negative")
    combos = [
        (setup.name, target, planner)
        for setup in design.setups
        for target in setup.targets
        for planner in design.planners
    ]
    if design.trials_per_participant > len(combos):
        raise ValueError(
            f"design asks for {design.trials_per_participant} trials but has only "
            f"{len(combos)} distinct (setup, target, planner) combinations"
        )
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(combos))[: design.trials_per_participant]
    return tuple(
        TrialSpec(position=i, setup=combos[k][0], target_id=combos[k][1], planner=combos[k][2])
        for i, k in enumerate(order)
    )
