"""Dragan et al.'s goal inference and legibility; the point-position observer's rankings."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planners.layouts import load_layout
from planners.legibility import (
    DEFAULT_BETA,
    FRACTION_MODES,
    goal_probabilities,
    legibility,
    observer_rankings,
    point_position_ranking,
)
from planners.straight import plan_straight_line

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# Dragan-style scene: two goals mirrored about the line the hand starts on.
START = np.array([0.0, 0.0, 0.0])
GOAL_A = np.array([-0.2, 0.5, 0.0])
GOAL_B = np.array([0.2, 0.5, 0.0])
GOALS = np.stack([GOAL_A, GOAL_B])

coord = st.floats(-1.0, 1.0, allow_nan=False)
point3 = st.tuples(coord, coord, coord).map(np.array)
points = st.lists(st.tuples(coord, coord, coord), min_size=2, max_size=12).map(np.array)
goal_sets = st.lists(st.tuples(coord, coord, coord), min_size=1, max_size=6).map(np.array)


def bezier(start: np.ndarray, control: np.ndarray, end: np.ndarray, n: int = 101) -> np.ndarray:
    """Quadratic Bezier curve sampled at n uniform parameters.  Shape: -> (n, 3)."""
    u = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - u) ** 2 * start + 2 * u * (1 - u) * control + u**2 * end


def test_default_beta_is_per_metre() -> None:
    assert DEFAULT_BETA == 10.0
    assert FRACTION_MODES == ("index", "arc_length")


# --- goal probabilities -----------------------------------------------------------------


@FAST
@given(points, goal_sets, point3, st.floats(0.0, 200.0))
def test_probabilities_are_a_distribution(pts, goals, start, beta) -> None:
    p = goal_probabilities(pts, goals, start, beta=beta)
    assert p.shape == (len(pts), len(goals))
    assert np.all(p >= 0) and np.all(p <= 1)
    np.testing.assert_allclose(p.sum(axis=1), 1.0, rtol=1e-12)


def test_at_the_start_the_belief_is_the_prior() -> None:
    prior = np.array([1.0, 3.0])
    p = goal_probabilities(START[None], GOALS, START, prior=prior)
    np.testing.assert_allclose(p, [[0.25, 0.75]])
    np.testing.assert_allclose(goal_probabilities(START[None], GOALS, START), [[0.5, 0.5]])


def test_dragan_formula_by_hand() -> None:
    q = np.array([-0.1, 0.25, 0.0])  # halfway to A
    gain = np.linalg.norm(GOALS - START, axis=1) - np.linalg.norm(GOALS - q, axis=1)
    odds = math.exp(2.5 * (gain[0] - gain[1])) * 2.0  # prior 2 : 1
    p = goal_probabilities(q[None], GOALS, START, beta=2.5, prior=[2.0, 1.0])
    assert p[0, 0] == pytest.approx(odds / (1 + odds), rel=1e-12)


def test_zero_beta_gives_the_prior_and_zero_prior_rules_a_goal_out() -> None:
    path = plan_straight_line(START, GOAL_A, 5)
    np.testing.assert_allclose(goal_probabilities(path, GOALS, START, beta=0), 0.5)
    p = goal_probabilities(path, GOALS, START, prior=[0.0, 1.0])
    np.testing.assert_array_equal(p, [[0.0, 1.0]] * 5)


def test_huge_beta_does_not_overflow() -> None:
    far = np.array([[50.0, 0.0, 0.0], [-50.0, 0.0, 0.0]])
    p = goal_probabilities(far[:1] * 0.9, far, np.zeros(3), beta=1e4)
    assert np.all(np.isfinite(p))
    np.testing.assert_allclose(p, [[1.0, 0.0]])


# --- legibility -------------------------------------------------------------------------


def test_a_straight_path_to_a_is_more_legible_for_a() -> None:
    path = plan_straight_line(START, GOAL_A, 50)
    for_a, for_b = legibility(path, GOALS, 0), legibility(path, GOALS, 1)
    assert for_a > 0.5 > for_b
    assert for_a + for_b == pytest.approx(1.0)  # two goals: the beliefs are complementary


def test_exaggerated_path_beats_the_straight_line() -> None:
    straight = plan_straight_line(START, GOAL_A, 101)
    previous = legibility(straight, GOALS, 0)
    for bow in (0.1, 0.2, 0.4):  # bend away from B, more and more
        curved = bezier(START, np.array([-0.2 - bow, 0.25, 0.0]), GOAL_A)
        value = legibility(curved, GOALS, 0)
        assert value > previous
        previous = value
    # Bending toward B instead makes it worse than the straight line.
    toward_b = bezier(START, np.array([0.3, 0.25, 0.0]), GOAL_A)
    assert legibility(toward_b, GOALS, 0) < legibility(straight, GOALS, 0)


def test_a_motionless_path_keeps_the_prior() -> None:
    still = np.repeat(START[None], 10, axis=0)
    assert legibility(still, GOALS, 0) == pytest.approx(0.5)
    assert legibility(still, GOALS, 1, prior=[1.0, 3.0]) == pytest.approx(0.75)


def test_the_weighting_f_of_t_by_hand() -> None:
    # Three samples with beliefs b0, b1, b2 at t = 0, 1, 2: weights 2, 1, 0.
    path = np.array([START, [-0.1, 0.25, 0.0], GOAL_A])
    b = goal_probabilities(path, GOALS, START)[:, 0]
    expected = (0.5 * (2 * b[0] + b[1]) + 0.5 * b[1]) / 2.0
    assert legibility(path, GOALS, 0, times=[0.0, 1.0, 2.0]) == pytest.approx(expected)


def test_affine_time_change_and_default_times() -> None:
    path = bezier(START, np.array([-0.4, 0.2, 0.0]), GOAL_A, 30)
    uniform = legibility(path, GOALS, 0)
    assert legibility(path, GOALS, 0, times=3.0 + 5.0 * np.linspace(0, 1, 30)) == pytest.approx(
        uniform, rel=1e-12
    )
    # Spending more time early (near the ambiguous start) lowers the score.
    slow_start = np.linspace(0, 1, 30) ** 0.5
    assert legibility(path, GOALS, 0, times=slow_start) < uniform


@FAST
@given(points, goal_sets, st.data())
def test_legibility_is_in_unit_interval(path, goals, data) -> None:
    target = data.draw(st.integers(0, len(goals) - 1))
    value = legibility(path, goals, target)
    assert 0.0 <= value <= 1.0


@FAST
@given(points, goal_sets, point3, st.data())
def test_translating_everything_changes_nothing(path, goals, shift, data) -> None:
    target = data.draw(st.integers(0, len(goals) - 1))
    assert legibility(path + 3 * shift, goals + 3 * shift, target) == pytest.approx(
        legibility(path, goals, target), abs=1e-9
    )


# --- point-position observer ------------------------------------------------------------


def test_ranking_on_the_row() -> None:
    row = load_layout("uncluttered_row").positions  # y = -0.06, -0.26, ..., -0.86
    above_third = row[2] + [0.0, 0.0, 0.3]  # height is ignored
    np.testing.assert_array_equal(point_position_ranking(above_third, row), [2, 1, 3, 0, 4])
    np.testing.assert_array_equal(
        point_position_ranking([0.52, -0.40], row), [2, 1, 3, 0, 4]
    )  # 2-D point
    np.testing.assert_array_equal(point_position_ranking([0.3, -0.9, 0.0], row), [4, 3, 2, 1, 0])


def test_ties_go_to_the_lower_index_despite_round_off() -> None:
    # 0.3 - 0.1 = 0.19999999999999998 but 0.1 - (-0.1) = 0.2: a tie up to round-off.
    goals = np.array([[0.3, 0.0], [-0.1, 0.0], [0.5, 0.0]])
    assert abs(0.3 - 0.1) != abs(-0.1 - 0.1)
    np.testing.assert_array_equal(point_position_ranking([0.1, 0.0], goals), [0, 1, 2])
    np.testing.assert_array_equal(point_position_ranking([0.1, 0.0], goals[[1, 0, 2]]), [0, 1, 2])
    # Goals that differ only in height are tied in x-y.
    stacked = np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    np.testing.assert_array_equal(point_position_ranking([0.0, 0.0, 0.0], stacked), [0, 1, 2])


def test_observer_rankings_along_a_reach() -> None:
    goals = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [1.0, 0.0, 0.0]])
    path = plan_straight_line(np.array([-0.2, 0.0, 0.3]), goals[2], 11)  # x = -0.2 ... 1.0
    rankings = observer_rankings(path, goals, [0.0, 0.5, 1.0])
    assert [r.tolist() for r in rankings] == [[0, 1, 2], [1, 0, 2], [2, 1, 0]]
    assert observer_rankings(path, goals, []) == []


def test_index_and_arc_length_fractions_differ_on_uneven_sampling() -> None:
    goals = np.array([[0.0, 0.0], [1.0, 0.0]])
    # Dense samples near the start: index 1/2 is at x = 0.2, arc length 1/2 at x = 0.6.
    xs = np.array([0.0, 0.1, 0.2, 0.6, 1.2])
    path = np.column_stack([xs, np.zeros(5), np.zeros(5)])
    (by_index,) = observer_rankings(path, goals, [0.5], by="index")
    (by_arc,) = observer_rankings(path, goals, [0.5], by="arc_length")
    assert by_index.tolist() == [0, 1] and by_arc.tolist() == [1, 0]


def test_arc_length_with_repeated_and_motionless_waypoints() -> None:
    goals = np.array([[0.0, 0.0], [1.0, 0.0]])
    path = np.array([[0.0, 0, 0], [0.0, 0, 0], [1.0, 0, 0], [1.0, 0, 0]])
    assert [r.tolist() for r in observer_rankings(path, goals, [0.4, 0.6], by="arc_length")] == [
        [0, 1],
        [1, 0],
    ]
    still = np.zeros((4, 3)) + [0.9, 0.0, 0.0]
    assert observer_rankings(still, goals, [0.0, 1.0], by="arc_length")[1].tolist() == [1, 0]


def test_index_fraction_halves_round_up() -> None:
    goals = np.array([[0.0, 0.0], [1.0, 0.0]])
    path = np.array([[0.0, 0, 0], [1.0, 0, 0]])  # fraction 0.5 -> index floor(0.5 + 0.5) = 1
    assert observer_rankings(path, goals, [0.5])[0].tolist() == [1, 0]


# --- errors -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"points": np.zeros(3)}, "points must have shape"),
        ({"points": np.zeros((2, 2))}, "points must have shape"),
        ({"points": np.zeros((0, 3))}, "points needs at least 1"),
        ({"points": [[np.nan, 0, 0]]}, "points must be finite"),
        ({"points": "abc"}, "points must be a numeric"),
        ({"goals": np.zeros((0, 3))}, "goals needs at least 1"),
        ({"goals": np.zeros((2, 2))}, "goals must have shape"),
        ({"goals": [[0, np.inf, 0]]}, "goals must be finite"),
        ({"start": np.zeros(2)}, "start must have shape"),
        ({"start": [0, 0, np.nan]}, "start must be finite"),
        ({"start": ["a", "b", "c"]}, "start must be a numeric"),
        ({"beta": -1.0}, "beta must be finite and >= 0"),
        ({"beta": math.inf}, "beta must be finite and >= 0"),
        ({"beta": math.nan}, "beta must be finite and >= 0"),
        ({"beta": True}, "beta must be a number"),
        ({"beta": "10"}, "beta must be a number"),
        ({"prior": [1.0]}, "prior must have shape"),
        ({"prior": [1.0, np.nan]}, "prior must be finite"),
        ({"prior": [1.0, -0.5]}, "prior weights must be >= 0"),
        ({"prior": [0.0, 0.0]}, "positive weight"),
        ({"prior": ["a", "b"]}, "prior must be a numeric"),
    ],
)
def test_goal_probabilities_errors(kwargs, message: str) -> None:
    args = {"points": np.zeros((2, 3)), "goals": GOALS, "start": START} | kwargs
    with pytest.raises(ValueError, match=message):
        goal_probabilities(args.pop("points"), args.pop("goals"), args.pop("start"), **args)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"trajectory": np.zeros((1, 3))}, "trajectory needs at least 2"),
        ({"trajectory": np.zeros((4, 2))}, "trajectory must have shape"),
        ({"goals": np.zeros(3)}, "goals must have shape"),
        ({"target": 2}, "target must lie in 0..1"),
        ({"target": -1}, "target must lie in 0..1"),
        ({"target": True}, "target must be an integer"),
        ({"target": 0.0}, "target must be an integer"),
        ({"times": np.arange(3.0)}, r"times must have shape \(4,\)"),
        ({"times": [0.0, 1.0, np.nan, 3.0]}, "times must be finite"),
        ({"times": [0.0, 1.0, 1.0, 3.0]}, "strictly increasing"),
        ({"times": [3.0, 2.0, 1.0, 0.0]}, "strictly increasing"),
        ({"times": ["a", "b", "c", "d"]}, "times must be a numeric"),
        ({"beta": -2.0}, "beta must be finite"),
        ({"prior": [1.0, 2.0, 3.0]}, "prior must have shape"),
    ],
)
def test_legibility_errors(kwargs, message: str) -> None:
    args = {"trajectory": plan_straight_line(START, GOAL_A, 4), "goals": GOALS, "target": 0}
    args |= kwargs
    with pytest.raises(ValueError, match=message):
        legibility(args.pop("trajectory"), args.pop("goals"), args.pop("target"), **args)


@pytest.mark.parametrize(
    ("point", "goals", "message"),
    [
        (np.zeros(4), GOALS, "point must have shape"),
        (np.zeros((1, 3)), GOALS, "point must have shape"),
        ([np.nan, 0.0], GOALS, "point must be finite"),
        (np.zeros(3), np.zeros((2, 4)), "goals must have shape"),
        (np.zeros(3), np.zeros((0, 2)), "goals needs at least 1"),
        (np.zeros(3), [[0.0, np.inf]], "goals must be finite"),
    ],
)
def test_point_position_ranking_errors(point, goals, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        point_position_ranking(point, goals)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"trajectory": np.zeros((3, 2))}, "trajectory must have shape"),
        ({"goals": np.zeros((2, 1))}, "goals must have shape"),
        ({"at_fractions": [[0.5]]}, r"at_fractions must have shape \(K,\)"),
        ({"at_fractions": [0.5, 1.5]}, r"at_fractions must lie in \[0, 1\]"),
        ({"at_fractions": [-0.1]}, r"at_fractions must lie in \[0, 1\]"),
        ({"at_fractions": [np.nan]}, r"at_fractions must lie in \[0, 1\]"),
        ({"at_fractions": ["a"]}, "at_fractions must be a numeric"),
        ({"by": "time"}, "unknown fraction mode 'time'; valid: index, arc_length"),
    ],
)
def test_observer_rankings_errors(kwargs, message: str) -> None:
    args = {"trajectory": plan_straight_line(START, GOAL_A, 4), "goals": GOALS}
    args |= {"at_fractions": [0.5]} | kwargs
    with pytest.raises(ValueError, match=message):
        observer_rankings(
            args.pop("trajectory"), args.pop("goals"), args.pop("at_fractions"), **args
        )
