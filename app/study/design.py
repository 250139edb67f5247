"""The study design as data: setups, targets, planners, sections and when participants rank.

This first design is the single trial of the foundation: one reach in the published
uncluttered row, planned as a straight line, split into 3 sections with rankings after
sections 1 and 2. The design's hash is stamped on every participant at enrolment.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass


@dataclass(frozen=True)
class Setup:
    """A table layout shown to participants and the object ids the robot may reach for."""

    name: str
    layout: str
    targets: tuple[int, ...]


@dataclass(frozen=True)
class StudyDesign:
    """Everything that decides a participant's schedule and step sequence."""

    name: str
    setups: tuple[Setup, ...]
    planners: tuple[str, ...]
    trials_per_participant: int
    n_sections: int
    rank_after_sections: tuple[int, ...]
    ranking_size: int

    def __post_init__(self) -> None:
        if not self.setups:
            raise ValueError("a study needs at least one setup")
        if not self.planners:
            raise ValueError("a study needs at least one planner")
        if self.trials_per_participant < 1:
            raise ValueError("trials_per_participant must be at least 1")
        if self.n_sections < 1:
            raise ValueError("n_sections must be at least 1")
        if any(not 1 <= s < self.n_sections for s in self.rank_after_sections):
            raise ValueError("rank_after_sections must name sections before the last one")
        if self.ranking_size < 1:
            raise ValueError("ranking_size must be at least 1")

    def setup(self, name: str) -> Setup:
        """The setup called `name` (KeyError if the design has none)."""
        for setup in self.setups:
            if setup.name == name:
                return setup
        raise KeyError(f"unknown setup {name!r}")

    @property
    def hash(self) -> str:
        """Stable SHA-256 of the design, stored with each participant's schedule."""
        canonical = json.dumps(asdict(self), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(canonical.encode()).hexdigest()


FOUNDATION_DESIGN = StudyDesign(
    name="foundation-single-trial",
    setups=(Setup(name="uncluttered", layout="uncluttered_row", targets=(1, 2, 3, 4, 5)),),
    planners=("straight_line",),
    trials_per_participant=1,
    n_sections=3,
    rank_after_sections=(1, 2),
    ranking_size=5,
)
