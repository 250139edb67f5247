"""Stand-ins for what the playback hub talks to: a viewer that records what it was sent, a
listener that records milestones (and one that ignores them), and arm poses that tell their
samples apart."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from app.viewer.hub import Milestone, ViewState


class FakeClient:
    def __init__(self) -> None:
        self.poses: list[np.ndarray] = []
        self.layouts: list[object] = []
        self.rankings: list[list[int]] = []

    def show_layout(self, layout: object) -> None:
        self.layouts.append(layout)

    def set_arm(self, arm_wxyz: np.ndarray) -> None:
        self.poses.append(arm_wxyz.copy())

    def show_ranking(self, ranking: list[int]) -> None:
        self.rankings.append(list(ranking))


class Silent:
    """A listener that stores nothing and tells the hub of no view."""

    def record(self, milestones: Sequence[Milestone]) -> dict[str, ViewState]:
        return {}


class Recorder:
    def __init__(self, shows: dict[str, ViewState] | None = None) -> None:
        self.events: list[tuple[str, str, int]] = []
        self.batches: list[int] = []
        self.shows = shows or {}

    def record(self, milestones: Sequence[Milestone]) -> dict[str, ViewState]:
        self.batches.append(len(milestones))
        self.events.extend((m.kind, m.token, m.play_id) for m in milestones)
        assert all(m.at.tzinfo is not None for m in milestones)
        return self.shows


def samples(n: int, offset: float = 0.0) -> np.ndarray:
    """n distinguishable arm poses; pose k has every entry equal to offset + k. Shape: (n, 7, 4)."""
    return np.broadcast_to((offset + np.arange(n, dtype=float))[:, None, None], (n, 7, 4)).copy()


def rest(value: float = -1.0) -> ViewState:
    return ViewState(layout="row", arm_wxyz=np.full((7, 4), value))
