"""Bodden et al.'s legible planner: objective, goal-set projection, invariances and errors."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import OptimizeResult, approx_fprime

import planners.bodden as bodden
from planners.baxter import Q_HOME_RIGHT, load_baxter
from planners.bodden import (
    HEURISTICS,
    PARAM_NAMES,
    BoddenParams,
    GoalSet,
    bodden_objective,
    plan_bodden,
    project_onto_goal_set,
)
from planners.layouts import load_layout
from planners.straight import plan_straight_line

START = load_baxter().fk(Q_HOME_RIGHT)[:3, 3]
ROW = load_layout("uncluttered_row").positions
TABLE_Z = -0.15


def _clutter() -> np.ndarray:
    """20 objects on a 0.5 m x 0.6 m patch of table in front of the right arm (seeded)."""
    rng = np.random.default_rng(20180305)
    n = 20
    return np.column_stack(
        [rng.uniform(0.40, 0.90, n), rng.uniform(-0.95, -0.35, n), np.full(n, TABLE_Z)]
    )


CLUTTER = _clutter()
FEW = settings(max_examples=4, deadline=None)


@pytest.fixture(scope="module")
def row_paths() -> list[np.ndarray]:
    return [plan_bodden(START, g, ROW) for g in ROW]


def _away_offsets(path: np.ndarray, target: np.ndarray, objects: np.ndarray) -> np.ndarray:
    """Signed x-y distance of each keyframe from the start-target line, + away from the others."""
    d = (target - START)[:2] / np.linalg.norm((target - START)[:2])
    normal = np.array([-d[1], d[0]])
    others = objects[np.linalg.norm(objects - target, axis=1) > 0]
    if normal @ (others.mean(axis=0)[:2] - START[:2]) > 0:
        normal = -normal
    return (path[:, :2] - START[:2]) @ normal


def test_endpoints_are_exact_and_there_are_15_keyframes(row_paths: list[np.ndarray]) -> None:
    for target, path in zip(ROW, row_paths, strict=True):
        assert path.shape == (15, 3)
        assert np.array_equal(path[0], START) and np.array_equal(path[-1], target)
        assert np.all(np.isfinite(path))


def test_beats_the_straight_line_for_every_row_object(row_paths: list[np.ndarray]) -> None:
    for target, path in zip(ROW, row_paths, strict=True):
        line = plan_straight_line(START, target, 15)
        assert bodden_objective(path, target, ROW) < bodden_objective(line, target, ROW)


def test_beats_the_straight_line_in_clutter() -> None:
    for target in CLUTTER[::2]:
        path = plan_bodden(START, target, CLUTTER)
        line = plan_straight_line(START, target, 15)
        assert bodden_objective(path, target, CLUTTER) < bodden_objective(line, target, CLUTTER)


def test_end_objects_bend_away_from_the_rest(row_paths: list[np.ndarray]) -> None:
    # The straight line has offset 0 everywhere; the legible reach swings out beyond the row's
    # end (by several centimetres) before coming back in, at every interior keyframe.
    for i in (0, len(ROW) - 1):
        offsets = _away_offsets(row_paths[i], ROW[i], ROW)
        line = _away_offsets(plan_straight_line(START, ROW[i], 15), ROW[i], ROW)
        np.testing.assert_allclose(line, 0.0, atol=1e-12)
        assert np.all(offsets[1:-1] > 0.005)
        assert offsets.max() > 0.04


def test_without_the_goal_term_the_path_stays_on_the_line() -> None:
    path = plan_bodden(START, ROW[0], ROW, w_G=0.0)
    np.testing.assert_allclose(_away_offsets(path, ROW[0], ROW), 0.0, atol=1e-6)


@pytest.mark.parametrize("heuristic", sorted(HEURISTICS))
def test_each_heuristic_plans_and_improves(heuristic: str) -> None:
    for target, objects in ((ROW[1], ROW), (CLUTTER[3], CLUTTER)):
        path = plan_bodden(START, target, objects, heuristic=heuristic)
        line = plan_straight_line(START, target, 15)
        assert path.shape == (15, 3)
        assert np.array_equal(path[0], START) and np.array_equal(path[-1], target)
        before = bodden_objective(line, target, objects, heuristic=heuristic)
        assert bodden_objective(path, target, objects, heuristic=heuristic) < before


@FEW
@given(
    shift=st.tuples(*[st.floats(-0.5, 0.5) for _ in range(3)]),
    index=st.integers(0, len(ROW) - 1),
)
def test_translation_invariance(shift: tuple[float, float, float], index: int) -> None:
    d = np.array(shift)
    path = plan_bodden(START, ROW[index], ROW)
    moved = plan_bodden(START + d, ROW[index] + d, ROW + d)
    np.testing.assert_allclose(moved - d, path, atol=1e-6)


@FEW
@given(data=st.data())
def test_permutation_invariance_of_objects(data: st.DataObject) -> None:
    objects = data.draw(st.sampled_from([ROW, CLUTTER[:8]]))
    index = data.draw(st.integers(0, len(objects) - 1))
    order = data.draw(st.permutations(range(len(objects))))
    path = plan_bodden(START, objects[index], objects)
    shuffled = plan_bodden(START, objects[index], objects[list(order)])
    np.testing.assert_allclose(shuffled, path, atol=1e-6)


def test_row_projection_clamps_onto_the_segment() -> None:
    goal = GoalSet.from_objects(ROW)
    assert goal.vertices.shape == (2, 2)
    points = np.array(
        [
            [0.30, -0.40, 0.10],  # beside the row: foot of the perpendicular
            [0.52, 0.50, 0.00],  # beyond the +y end
            [0.90, -1.50, -0.30],  # beyond the -y end
        ]
    )
    expected = np.array([[0.52, -0.40, TABLE_Z], [0.52, -0.06, TABLE_Z], [0.52, -0.86, TABLE_Z]])
    np.testing.assert_allclose(project_onto_goal_set(points, ROW), expected, atol=1e-12)
    np.testing.assert_allclose(project_onto_goal_set(points[0], ROW), expected[0], atol=1e-12)


def test_hull_projection_inside_is_identity_outside_is_nearest() -> None:
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5, 0]], dtype=float)
    goal = GoalSet.from_objects(square)
    assert len(goal.vertices) == 4  # the interior object is not a vertex
    inside = np.array([[0.2, 0.7, 0.4], [0.5, 0.5, -1.0], [1.0, 0.3, 0.2]])
    np.testing.assert_allclose(
        project_onto_goal_set(inside, square), np.column_stack([inside[:, :2], np.zeros(3)])
    )
    outside = np.array([[0.3, -2.0, 1.0], [1.5, 0.6, 0.0], [2.0, 3.0, 0.0], [-1.0, -0.5, 0.0]])
    nearest = np.array([[0.3, 0.0, 0.0], [1.0, 0.6, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
    np.testing.assert_allclose(project_onto_goal_set(outside, square), nearest, atol=1e-12)
    # Brute force against a dense sampling of a triangle's boundary.
    tri = np.array([[0.4, -0.9, TABLE_Z], [0.9, -0.5, TABLE_Z], [0.5, -0.3, TABLE_Z]])
    s = np.linspace(0, 1, 20001)[:, None]
    boundary = np.vstack([(1 - s) * tri[i, :2] + s * tri[(i + 1) % 3, :2] for i in range(3)])
    for p in np.random.default_rng(1).uniform([0.0, -1.3, 0.0], [1.3, 0.1, 0.3], (50, 3)):
        got = project_onto_goal_set(p, tri)
        d2 = np.sum((boundary - p[:2]) ** 2, axis=1)
        assert got[2] == TABLE_Z
        if not np.allclose(got[:2], p[:2]):  # outside: the nearest boundary point
            assert np.linalg.norm(got[:2] - boundary[np.argmin(d2)]) < 1e-4


def test_goal_set_degenerate_cases() -> None:
    one = np.array([[0.5, -0.5, TABLE_Z]])
    np.testing.assert_allclose(project_onto_goal_set([0.1, 0.2, 0.3], one), one[0])
    jittered = ROW + np.array([1e-13, 0, 0]) * np.arange(5)[:, None] ** 2
    assert GoalSet.from_objects(jittered).vertices.shape == (2, 2)
    stacked = np.array([[0.5, -0.5, -0.10], [0.5, -0.5, -0.20]])  # same x-y, mean height
    got = project_onto_goal_set([0.0, 0.0, 0.0], stacked)
    np.testing.assert_allclose(got, np.array([0.5, -0.5, -0.15]))


def test_objective_by_hand_shows_the_fraction_convention() -> None:
    # N = 3 keyframes, velocity heuristic: P_t = proj(x_t + (N - t) xdot_t), fraction 1 - t/N.
    objects = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0]])
    target = objects[1]
    path = np.array([[1.0, 2.0, 1.0], [1.5, 1.0, 0.5], [4.0, 0.0, 0.0]])
    p = BoddenParams(n_keyframes=3, w_v=2.0, w_G=3.0, w_S=5.0)
    v1, v2 = path[1] - path[0], path[2] - path[1]
    p1 = np.array([np.clip((path[1] + 2 * v1)[0], 0, 4), 0, 0])
    p2 = np.array([np.clip((path[2] + 1 * v2)[0], 0, 4), 0, 0])
    expected = (
        2.0 * (v1 @ v1 + v2 @ v2)
        + 3.0 * (np.sum((target - p1) ** 2) + np.sum((target - p2) ** 2))
        + 5.0 * np.sum((target - path) ** 2)
    )
    got = bodden_objective(path, target, objects, heuristic="velocity", params=p)
    assert got == pytest.approx(expected, rel=1e-12)


def test_straight_line_is_read_correctly_by_pointing_and_velocity() -> None:
    # On the evenly spaced straight line the motion points exactly at the target, and the
    # velocity extrapolation lands one step past it: for an end object both predict g.
    line = plan_straight_line(START, ROW[0], 15)
    no_goal_term = bodden_objective(line, ROW[0], ROW, params=BoddenParams(w_G=0.0))
    for heuristic in ("pointing", "velocity"):
        got = bodden_objective(line, ROW[0], ROW, heuristic=heuristic)
        assert got == pytest.approx(no_goal_term, rel=1e-9)
    assert bodden_objective(line, ROW[0], ROW) > no_goal_term + 1.0


@pytest.mark.parametrize("heuristic", sorted(HEURISTICS))
def test_analytic_gradient_matches_finite_differences(heuristic: str) -> None:
    rng = np.random.default_rng(7)
    fn, p = HEURISTICS[heuristic], BoddenParams()
    for objects in (ROW, CLUTTER):
        target = objects[2]
        goal = GoalSet.from_objects(objects)
        path = plan_straight_line(START, target, 15) + rng.normal(0.0, 0.03, (15, 3))

        def value(flat: np.ndarray, goal: GoalSet = goal, target: np.ndarray = target) -> float:
            return bodden._objective(flat.reshape(15, 3), target, goal, fn, p)[0]

        grad = bodden._objective(path, target, goal, fn, p)[1].ravel()
        numeric = approx_fprime(path.ravel(), value, 1e-7)
        np.testing.assert_allclose(grad, numeric, atol=5e-3 * np.abs(grad).max())


def test_params_defaults_overrides_and_validation() -> None:
    p = BoddenParams()
    assert (p.n_keyframes, p.w_v, p.w_G, p.w_S, p.max_iter, p.tol) == (15, 75, 7.5, 0.75, 200, 1e-6)
    assert PARAM_NAMES[:6] == ("n_keyframes", "w_v", "w_G", "w_S", "max_iter", "tol")
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.w_v = 1.0  # type: ignore[misc]
    assert plan_bodden(START, ROW[2], ROW, n_keyframes=7).shape == (7, 3)
    bad: list[tuple[dict[str, Any], str]] = [
        ({"n_keyframes": 2}, "at least 3"),
        ({"n_keyframes": 15.0}, "integer"),
        ({"n_keyframes": True}, "integer"),
        ({"max_iter": 0}, "at least 1"),
        ({"w_v": -1.0}, "negative"),
        ({"w_G": float("nan")}, "finite"),
        ({"w_S": "1"}, "number"),
        ({"tol": 0.0}, "positive"),
    ]
    for kwargs, message in bad:
        with pytest.raises(ValueError, match=message):
            BoddenParams(**kwargs)
        with pytest.raises(ValueError, match=message):
            plan_bodden(START, ROW[0], ROW, **kwargs)


def test_unknown_params_list_the_valid_ones() -> None:
    with pytest.raises(ValueError, match=r"unknown parameter\(s\) \['w_goal'\].*n_keyframes.*tol"):
        plan_bodden(START, ROW[0], ROW, w_goal=1.0)


def test_every_input_error() -> None:
    cases: list[tuple[tuple[Any, ...], dict[str, Any], str]] = [
        (([0.0, 0.0], ROW[0], ROW), {}, "start must have shape"),
        ((START, ROW[0][:2], ROW), {}, "target must have shape"),
        ((START, ROW[0], ROW[:, :2]), {}, "objects must have shape"),
        ((START, ROW[0], np.zeros((0, 3))), {}, "objects must have shape"),
        ((START, ROW[0], ROW[0]), {}, "objects must have shape"),
        (([np.nan, 0.0, 0.0], ROW[0], ROW), {}, "start must be finite"),
        ((START, [np.inf, 0.0, 0.0], ROW), {}, "target must be finite"),
        ((START, ROW[0], np.vstack([ROW, [np.nan, 0, 0]])), {}, "objects must be finite"),
        ((ROW[0], ROW[0], ROW), {}, "coincide"),
        ((START, ROW[0] + 1e-6, ROW), {}, "not one of the objects"),
        ((START, ROW[0], ROW), {"heuristic": "gaze"}, "point_position, velocity, pointing"),
        ((START, ROW[0], ROW), {"heuristic": 3}, "unknown heuristic"),
    ]
    for args, kwargs, message in cases:
        with pytest.raises(ValueError, match=message):
            plan_bodden(*args, **kwargs)
    assert plan_bodden(START, ROW[0] + 1e-10, ROW).shape == (15, 3)  # within 1e-9 is the object


def test_objective_and_projection_input_errors() -> None:
    line = plan_straight_line(START, ROW[0], 15)
    cases: list[tuple[tuple[Any, ...], dict[str, Any], str]] = [
        ((line[:10], ROW[0], ROW), {}, r"path must have shape \(15, 3\)"),
        ((np.where(line > 0, np.nan, line), ROW[0], ROW), {}, "path must be finite"),
        ((line, ROW[0] + 0.1, ROW), {}, "not one of the objects"),
        ((line, ROW[0], ROW), {"heuristic": "gaze"}, "unknown heuristic"),
        ((line, ROW[0], ROW), {"params": {"w_v": 1.0}}, "BoddenParams"),
    ]
    for args, kwargs, message in cases:
        with pytest.raises(ValueError, match=message):
            bodden_objective(*args, **kwargs)
    with pytest.raises(ValueError, match="points must have shape"):
        project_onto_goal_set(np.zeros((2, 2)), ROW)
    with pytest.raises(ValueError, match="points must be finite"):
        project_onto_goal_set([np.nan, 0.0, 0.0], ROW)
    with pytest.raises(ValueError, match="objects must have shape"):
        project_onto_goal_set([0.0, 0.0, 0.0], [1.0, 2.0, 3.0])


def _fake_solver(iterates: list[np.ndarray], final: np.ndarray) -> Callable[..., OptimizeResult]:
    """A stand-in for SLSQP that visits ``iterates`` and then fails at ``final``."""

    def fake_minimize(
        fun: object, x0: np.ndarray, *, callback: Callable[[np.ndarray], None], **_: object
    ) -> OptimizeResult:
        for x in iterates:
            callback(x.ravel())
        return OptimizeResult(x=final.ravel(), success=False, message="fake: iteration limit")

    return fake_minimize


def test_failed_solve_returns_the_best_feasible_iterate(
    row_paths: list[np.ndarray], monkeypatch: pytest.MonkeyPatch
) -> None:
    good = row_paths[0]
    line = plan_straight_line(START, ROW[0], 15)
    off = good.copy()
    off[0] += 1e-3  # infeasible, and ignored even though its objective may be low
    worse = line.copy()
    worse[5:10] += 0.3
    monkeypatch.setattr(bodden, "minimize", _fake_solver([worse, off, good], worse))
    np.testing.assert_allclose(plan_bodden(START, ROW[0], ROW), good, atol=1e-12)


def test_failed_solve_without_a_usable_iterate_raises(monkeypatch: pytest.MonkeyPatch) -> None:
    line = plan_straight_line(START, ROW[0], 15)
    infeasible = line + 1e-3
    worse = line.copy()
    worse[5:10] += 0.3
    for iterates, final in (([], infeasible), ([worse], worse)):
        monkeypatch.setattr(bodden, "minimize", _fake_solver(iterates, final))
        with pytest.raises(RuntimeError, match="fake: iteration limit"):
            plan_bodden(START, ROW[0], ROW)


# --- the published study code's variants ---------------------------------------------------------


def test_study_variants_default_off() -> None:
    p = BoddenParams()
    assert (p.prediction, p.initial_guess) == ("goal_set", "straight_line")
    assert p.study_height_clamp == (-0.03, 0.112) and p.study_height_reference == 0.0
    for bad in (
        {"prediction": "hull"},
        {"initial_guess": "random"},
        {"study_height_clamp": (0.1, 0.0)},
    ):
        with pytest.raises(ValueError, match="must be"):
            BoddenParams(**bad)


def test_study_line_prediction_by_hand() -> None:
    line = bodden.StudyLine.from_objects(ROW, (-0.03, 0.112), 0.0)
    points = np.array(
        [
            [0.7, -0.30, 0.05],  # beside the row, within the clamp: P_z = -z
            [0.3, 0.20, 0.50],  # beyond the row's end, above the clamp
            [0.5, -0.50, -0.10],  # below the clamp
        ]
    )
    pred, jac = line.project(points)
    np.testing.assert_allclose(pred[0], [0.52, -0.30, -0.05], atol=1e-12)
    np.testing.assert_allclose(pred[1], [0.52, -0.06, -0.112], atol=1e-12)  # clamped end
    np.testing.assert_allclose(pred[2], [0.52, -0.50, 0.03], atol=1e-12)
    np.testing.assert_allclose(jac[0], np.diag([0.0, 1.0, -1.0]), atol=1e-12)
    np.testing.assert_allclose(jac[1], 0.0)
    np.testing.assert_allclose(jac[2], np.diag([0.0, 1.0, 0.0]), atol=1e-12)


def test_study_line_objective_gradient_matches_finite_differences() -> None:
    p = BoddenParams(prediction="study_line")
    target = ROW[1]
    path = plan_straight_line(START, target, p.n_keyframes) + np.array([0.01, -0.02, 0.03])
    goal = bodden._goal_set(ROW, p)
    fn = HEURISTICS["point_position"]
    value, grad = bodden._objective(path, target, goal, fn, p)
    numeric = approx_fprime(
        path.ravel(), lambda f: bodden._objective(f.reshape(-1, 3), target, goal, fn, p)[0], 1e-7
    )
    np.testing.assert_allclose(grad.ravel(), numeric, rtol=1e-4, atol=1e-4)
    assert value == bodden_objective(path, target, ROW, params=p)


@pytest.mark.parametrize("initial_guess", ["straight_line", "zero"])
def test_study_variants_plan_a_better_than_straight_path(initial_guess: str) -> None:
    params = {"prediction": "study_line", "initial_guess": initial_guess}
    p = BoddenParams(**params)
    for target in ROW[[0, 2, 4]]:
        path = plan_bodden(START, target, ROW, **params)
        assert path.shape == (p.n_keyframes, 3)
        assert np.array_equal(path[0], START) and np.array_equal(path[-1], target)
        line = plan_straight_line(START, target, p.n_keyframes)
        assert bodden_objective(path, target, ROW, params=p) < bodden_objective(
            line, target, ROW, params=p
        )


def test_zero_guess_finds_the_default_optimum_on_the_row() -> None:
    default = plan_bodden(START, ROW[2], ROW)
    zero = plan_bodden(START, ROW[2], ROW, initial_guess="zero")
    assert bodden_objective(zero, ROW[2], ROW) == pytest.approx(
        bodden_objective(default, ROW[2], ROW), rel=1e-3
    )
