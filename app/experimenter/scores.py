"""The paper's outcome measure, defined once: the rank-distance score of a ranking.

A participant ranks objects (rank 1 = the one they think the robot reaches for). The paper sums,
over the ranks until the target was guessed, the x-y distance from each guessed object to the
target, balanced by the mean x-y distance from the target to every other object of the layout:

    score = sum_{k < rank(target)} |xy(guess_k) - xy(target)| / D,
    D = mean_{o != target} |xy(o) - xy(target)|

It is 0 when rank 1 is the target. When the target is not ranked at all the sum runs over every
rank and the score is flagged incomplete (``complete = False``): a lower bound of what it would be.
The balanced distance of the guess at rank k alone is what the paper's Figs. 4-5 plot per rank.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class RankingScore:
    """What one ranking scores against its target."""

    score: float  # the rank-distance score (balanced)
    complete: bool  # False when the target was not ranked (the score sums every rank)
    target_rank: int | None  # 1-based, None when not ranked
    balanced_distances: tuple[float, ...]  # per rank position: |guess - target| / mean distance

    @property
    def correct(self) -> bool:
        """Rank 1 is the target (top-1 accuracy)."""
        return self.target_rank == 1


def mean_distance_to_others(xy: np.ndarray, target_index: int) -> float:
    """Mean x-y distance from the target to every other object. Shape: xy (N, 2+) -> float."""
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] < 2:
        raise ValueError(f"xy must have shape (N, 2) or (N, 3), got {xy.shape}")
    if xy.shape[0] < 2:
        raise ValueError("a layout needs at least 2 objects to balance distances")
    if not 0 <= target_index < xy.shape[0]:
        raise ValueError(f"target_index {target_index} is outside 0..{xy.shape[0] - 1}")
    d = np.linalg.norm(xy[:, :2] - xy[target_index, :2], axis=1)
    mean = float(np.delete(d, target_index).mean())
    if mean <= 0:
        raise ValueError("every other object is at the target's position")
    return mean


def score_ranking(
    ranking: Sequence[int], target_id: int, positions: Mapping[int, Any]
) -> RankingScore:
    """Score object ids ranked first to last against the target; positions by object id.

    Shape: each position (2,) or (3,), only x and y are used.
    """
    if target_id not in positions:
        raise ValueError(f"the target {target_id} is not an object of the layout")
    unknown = [object_id for object_id in ranking if object_id not in positions]
    if unknown:
        raise ValueError(f"ranked objects {unknown} are not objects of the layout")
    if len(set(ranking)) != len(ranking):
        raise ValueError("a ranking names each object at most once")
    ids = list(positions)
    xy = np.array([np.asarray(positions[i], dtype=float)[:2] for i in ids])
    target_index = ids.index(target_id)
    scale = mean_distance_to_others(xy, target_index)
    by_id = dict(zip(ids, xy, strict=True))
    balanced = tuple(
        float(np.linalg.norm(by_id[object_id] - xy[target_index]) / scale) for object_id in ranking
    )
    if target_id in ranking:
        rank = list(ranking).index(target_id) + 1
        return RankingScore(
            score=float(sum(balanced[: rank - 1])),
            complete=True,
            target_rank=rank,
            balanced_distances=balanced,
        )
    return RankingScore(
        score=float(sum(balanced)), complete=False, target_rank=None, balanced_distances=balanced
    )
