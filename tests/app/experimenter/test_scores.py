"""The rank-distance score on hand-built rankings, its invariances and its errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from app.experimenter.scores import mean_distance_to_others, score_ranking

# A row: 1 at x=0, 2 at x=1, 3 at x=2, 4 at x=3 (metres; z ignored).
ROW = {1: (0.0, 0.0, 0.7), 2: (1.0, 0.0, 0.7), 3: (2.0, 0.0, 0.7), 4: (3.0, 0.0, 0.7)}


def test_target_at_rank_one_scores_zero() -> None:
    s = score_ranking([2, 1, 3], 2, ROW)
    assert (s.score, s.complete, s.target_rank, s.correct) == (0.0, True, 1, True)


def test_target_at_rank_three_sums_the_two_guesses_before_it() -> None:
    # Target 1: distances to 2, 3, 4 are 1, 2, 3 -> mean 2. Guesses 4 then 2: (3 + 1) / 2.
    s = score_ranking([4, 2, 1], 1, ROW)
    assert s.score == pytest.approx(2.0)
    assert (s.complete, s.target_rank, s.correct) == (True, 3, False)
    assert s.balanced_distances == pytest.approx((1.5, 0.5, 0.0))


def test_target_not_ranked_sums_every_rank_and_is_flagged() -> None:
    s = score_ranking([4, 3], 1, ROW)
    assert s.score == pytest.approx((3 + 2) / 2)
    assert (s.complete, s.target_rank, s.correct) == (False, None, False)


def test_only_x_and_y_count() -> None:
    lifted = {k: (x, y, z + 5 * k) for k, (x, y, z) in ROW.items()}
    assert score_ranking([4, 2, 1], 1, lifted).score == pytest.approx(2.0)


@given(
    st.floats(0.1, 10),
    st.floats(-math.pi, math.pi),
    st.tuples(st.floats(-5, 5), st.floats(-5, 5)),
    st.permutations([1, 2, 3, 4]),
)
def test_the_score_is_unchanged_by_scale_rotation_and_shift(
    scale: float, angle: float, shift: tuple[float, float], ranking: list[int]
) -> None:
    c, s = math.cos(angle), math.sin(angle)
    moved = {
        k: (scale * (c * x - s * y) + shift[0], scale * (s * x + c * y) + shift[1])
        for k, (x, y, _z) in ROW.items()
    }
    for target in ROW:
        assert score_ranking(ranking, target, moved).score == pytest.approx(
            score_ranking(ranking, target, ROW).score, abs=1e-9
        )


@pytest.mark.parametrize(
    ("ranking", "target", "message"),
    [
        ([1, 2], 9, "the target 9 is not an object"),
        ([1, 7], 1, r"ranked objects \[7\] are not objects"),
        ([1, 1], 2, "each object at most once"),
    ],
)
def test_bad_rankings_say_what_is_wrong(ranking: list[int], target: int, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        score_ranking(ranking, target, ROW)


def test_bad_layouts_say_what_is_wrong() -> None:
    with pytest.raises(ValueError, match="at least 2 objects"):
        mean_distance_to_others(np.zeros((1, 2)), 0)
    with pytest.raises(ValueError, match="shape"):
        mean_distance_to_others(np.zeros((3,)), 0)
    with pytest.raises(ValueError, match="outside"):
        mean_distance_to_others(np.zeros((3, 2)), 5)
    with pytest.raises(ValueError, match="at the target's position"):
        mean_distance_to_others(np.zeros((3, 2)), 0)
