"""Simulated participants: goal inference and point position, in 3-D and through a camera;
people with their own beta and lapses; Plackett-Luce rankings; the batch simulation of a study.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.special import logsumexp

import planners
from planners.layouts import load_layout
from planners.motions import Motion, MotionRequest
from planners.observers import (
    DEFAULT_BETA_MEDIAN,
    DEFAULT_BETA_MEDIAN_CAMERA,
    DEFAULT_FOV_Y_DEG,
    DEFAULT_LAPSE_RATE,
    DEFAULT_MODEL,
    MODELS,
    VIEWS,
    ObserverCamera,
    ObserverParams,
    Participants,
    SeenMotion,
    draw_participants,
    goal_log_probabilities,
    observer_evidence,
    point_position_log_scores,
    project_to_image,
    sample_rankings,
    seen_motion,
    simulate_rankings,
    top1_correct,
)
from planners.straight import plan_straight_line
from planners.trajectory import Trajectory, sample_path

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# Two goals mirrored about the line the hand starts on (as in Dragan et al.'s figures).
START = np.array([0.0, 0.0, 0.0])
GOAL_A = np.array([-0.2, 0.5, 0.0])
GOAL_B = np.array([0.2, 0.5, 0.0])
GOALS = np.stack([GOAL_A, GOAL_B])
# A camera in front of the two goals, looking back at the start from above.
CAMERA = ObserverCamera(position=[0.0, 1.2, 0.6], look_at=[0.0, 0.2, 0.0])
# The published home gripper position (README: every trajectory starts there), base frame.
HOME = np.array([0.224, -0.647, 0.073])

coord = st.floats(-1.0, 1.0, allow_nan=False)
point3 = st.tuples(coord, coord, coord).map(np.array)
paths = st.lists(st.tuples(coord, coord, coord), min_size=1, max_size=10).map(np.array)
goal_sets = st.lists(st.tuples(coord, coord, coord), min_size=1, max_size=6).map(np.array)
betas = st.floats(0.0, 100.0)


def rotation(angles: tuple[float, float, float]) -> np.ndarray:
    """Rotation about z, then y, then x by the given angles (rad).  Shape: -> (3, 3)."""
    a, b, c = angles
    rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    rx = np.array([[1, 0, 0], [0, math.cos(c), -math.sin(c)], [0, math.sin(c), math.cos(c)]])
    return rx @ ry @ rz


def line(start: np.ndarray, end: np.ndarray, n: int = 11) -> np.ndarray:
    return plan_straight_line(start, end, n)


def straight_motion(layout_name: str, target_id: int) -> Motion:
    """A straight reach from home, timed as the study's (no IK: the joints are zeros)."""
    layout = load_layout(layout_name)
    path = plan_straight_line(HOME, layout.by_id(target_id).position, 60)
    t, p, cuts = sample_path(path, peak_speed=0.15)
    trajectory = Trajectory(t=t, p_base_gripper=p, q=np.zeros((len(t), 7)), cuts=cuts)
    request = MotionRequest(layout, target_id, "straight_line")
    return Motion(request=request, path=path, trajectory=trajectory, key="test")


def seen_of(paths_: list[np.ndarray], goals: np.ndarray, target: int = 0) -> SeenMotion:
    return SeenMotion(paths=tuple(paths_), goals=goals, target=target, camera=CAMERA)


# --- goal inference -----------------------------------------------------------------------------


def test_the_package_exports_the_observers() -> None:
    for name in ("ObserverCamera", "ObserverParams", "simulate_rankings", "seen_motion"):
        assert name in planners.__all__ and hasattr(planners, name)
    assert DEFAULT_MODEL == "goal_inference"
    assert MODELS == ("goal_inference", "point_position") and VIEWS == ("3d", "camera")


@pytest.mark.parametrize("view", VIEWS)
def test_a_path_straight_at_a_makes_a_most_probable(view: str) -> None:
    for end in (0.3, 0.6, 0.9):
        seen = line(START, START + end * (GOAL_A - START))
        p = np.exp(goal_log_probabilities(seen, GOALS, view=view, camera=CAMERA))
        assert p[0] > 0.5 > p[1]
        assert p.sum() == pytest.approx(1.0)


@pytest.mark.parametrize("view", VIEWS)
def test_mirror_goals_are_equally_probable_on_the_mirror_line(view: str) -> None:
    seen = line(START, np.array([0.0, 0.3, 0.0]))  # straight between A and B
    p = np.exp(goal_log_probabilities(seen, GOALS, view=view, camera=CAMERA))
    assert p[0] == pytest.approx(p[1], rel=1e-12) == pytest.approx(0.5)


def test_dragan_formula_by_hand_with_the_path_cost() -> None:
    seen = np.array([START, [-0.1, 0.1, 0.0], [-0.1, 0.25, 0.0]])
    travelled = math.hypot(0.1, 0.1) + 0.15
    v_start = np.linalg.norm(GOALS - START, axis=1)
    v_now = np.linalg.norm(GOALS - seen[-1], axis=1)
    np.testing.assert_allclose(observer_evidence(seen, GOALS), v_start - travelled - v_now)
    # P(G) exp(-beta (C + V_G(Q))) / exp(-beta V_G(S)), prior 2 : 1, normalised by hand.
    beta, prior = 7.0, np.array([2.0, 1.0]) / 3.0
    weights = prior * np.exp(-beta * (travelled + v_now)) / np.exp(-beta * v_start)
    np.testing.assert_allclose(
        goal_log_probabilities(seen, GOALS, beta=beta, prior=[2.0, 1.0]),
        np.log(weights / weights.sum()),
        rtol=1e-12,
    )


@pytest.mark.parametrize("view", VIEWS)
def test_the_path_cost_cancels_across_goals(view: str) -> None:
    q = np.array([-0.1, 0.3, 0.0])
    direct = np.array([START, q])
    detour = np.array([START, [0.3, 0.1, 0.1], [0.2, 0.4, 0.0], q])  # same S and Q, longer
    e_direct = observer_evidence(direct, GOALS, view=view, camera=CAMERA)
    e_detour = observer_evidence(detour, GOALS, view=view, camera=CAMERA)
    shift = e_direct - e_detour
    assert shift[0] > 0 and shift[0] == pytest.approx(shift[1], rel=1e-12)  # -Delta C for all
    np.testing.assert_allclose(
        goal_log_probabilities(direct, GOALS, view=view, camera=CAMERA),
        goal_log_probabilities(detour, GOALS, view=view, camera=CAMERA),
        atol=1e-12,
    )


@FAST
@given(paths, goal_sets, betas)
def test_log_probabilities_are_a_distribution(seen, goals, beta) -> None:
    log_p = goal_log_probabilities(seen, goals, beta=beta)
    assert log_p.shape == (len(goals),)
    assert np.all(log_p <= 1e-12)
    assert logsumexp(log_p) == pytest.approx(0.0, abs=1e-12)


@FAST
@given(paths, goal_sets)
def test_goal_inference_evidence_is_never_positive(seen, goals) -> None:
    # Triangle inequality: the path seen is at least as long as V_G(S) - V_G(Q).
    assert np.all(observer_evidence(seen, goals) <= 1e-12)


def test_before_any_motion_the_belief_is_the_prior() -> None:
    np.testing.assert_allclose(np.exp(goal_log_probabilities(START[None], GOALS)), [0.5, 0.5])
    np.testing.assert_allclose(
        np.exp(goal_log_probabilities(START[None], GOALS, prior=[1.0, 3.0])), [0.25, 0.75]
    )


def test_zero_beta_gives_the_prior_and_a_zero_prior_rules_a_goal_out() -> None:
    seen = line(START, GOAL_A)
    np.testing.assert_allclose(np.exp(goal_log_probabilities(seen, GOALS, beta=0)), [0.5, 0.5])
    log_p = goal_log_probabilities(seen, GOALS, prior=[0.0, 1.0])
    assert log_p[0] == -np.inf and log_p[1] == 0.0


def test_huge_beta_does_not_overflow() -> None:
    far = np.array([[50.0, 0.0, 0.0], [-50.0, 0.0, 0.0]])
    log_p = goal_log_probabilities(line(START, far[0] * 0.9), far, beta=1e4)
    assert np.isfinite(log_p[0]) and np.exp(log_p[0]) == pytest.approx(1.0)


@FAST
@given(paths, goal_sets, point3, st.tuples(coord, coord, coord), betas)
def test_moving_and_turning_the_whole_scene_changes_nothing_in_3d(
    seen, goals, shift, angles, beta
) -> None:
    R = rotation(angles)
    moved = goal_log_probabilities(seen @ R.T + 3 * shift, goals @ R.T + 3 * shift, beta=beta)
    np.testing.assert_allclose(moved, goal_log_probabilities(seen, goals, beta=beta), atol=1e-8)


def test_in_3d_scaling_the_scene_is_scaling_beta() -> None:
    seen = line(START, [-0.1, 0.3, 0.1])
    np.testing.assert_allclose(
        goal_log_probabilities(2 * seen, 2 * GOALS, beta=5.0),
        goal_log_probabilities(seen, GOALS, beta=10.0),
        rtol=1e-12,
    )


@FAST
@given(st.floats(-math.pi, math.pi), point3, st.floats(0.2, 5.0), betas)
def test_the_camera_view_is_invariant_to_moving_turning_and_scaling_scene_and_camera(
    angle, shift, scale, beta
) -> None:
    # Up stays +z, so the scene may turn about z; it may move and grow as a whole.
    R = rotation((angle, 0.0, 0.0))

    def moved(x: np.ndarray) -> np.ndarray:
        return scale * (np.asarray(x) @ R.T) + shift

    seen = line(START, [-0.1, 0.3, 0.05])
    camera = ObserverCamera(moved(CAMERA.position), moved(CAMERA.look_at))
    expected = goal_log_probabilities(seen, GOALS, beta=beta, view="camera", camera=CAMERA)
    got = goal_log_probabilities(moved(seen), moved(GOALS), beta=beta, view="camera", camera=camera)
    np.testing.assert_allclose(got, expected, atol=1e-8)


@FAST
@given(paths, goal_sets, st.floats(0.0, 50.0), st.floats(1.0, 4.0))
def test_a_larger_beta_sharpens_the_belief(seen, goals, beta, factor) -> None:
    soft = np.exp(goal_log_probabilities(seen, goals, beta=beta))
    sharp = np.exp(goal_log_probabilities(seen, goals, beta=beta * factor))
    assert sharp.max() >= soft.max() - 1e-12

    def entropy(p: np.ndarray) -> float:
        return float(-np.sum(p[p > 0] * np.log(p[p > 0])))

    assert entropy(sharp) <= entropy(soft) + 1e-9


def test_depth_is_lost_in_the_camera_view() -> None:
    # Two goals on one ray from the camera: the same point in the image, so equally probable,
    # while in 3-D the nearer one is clearly preferred by a path toward it.
    camera = ObserverCamera(position=[0.0, -1.0, 0.0], look_at=[0.0, 0.0, 0.0])
    goals = np.array([[0.1, 0.0, 0.0], [0.2, 1.0, 0.0]])
    seen = line(np.array([0.4, -0.2, 0.0]), np.array([0.12, -0.02, 0.0]))
    in_3d = np.exp(goal_log_probabilities(seen, goals))
    on_screen = np.exp(goal_log_probabilities(seen, goals, view="camera", camera=camera))
    assert in_3d[0] > 0.9
    assert on_screen[0] == pytest.approx(0.5, abs=1e-9)


# --- the camera ---------------------------------------------------------------------------------


def test_the_optical_axis_lands_at_the_image_centre() -> None:
    axis = CAMERA.look_at - CAMERA.position
    on_axis = CAMERA.position + np.outer([0.1, 1.0, 3.5], axis)
    np.testing.assert_allclose(project_to_image(on_axis, CAMERA), 0.0, atol=1e-12)


def test_image_axes_and_the_field_of_view_by_hand() -> None:
    # At the origin looking along +x: right is -y, up is +z.
    camera = ObserverCamera(position=[0.0, 0.0, 0.0], look_at=[1.0, 0.0, 0.0], fov_y_deg=90.0)
    points = np.array([[2.0, 0.0, 2.0], [2.0, -1.0, 0.0], [4.0, 0.0, -1.0]])
    # tan(45 deg) = 1: a point 45 deg above the axis is at the top edge, y = 1.
    np.testing.assert_allclose(
        project_to_image(points, camera), [[0.0, 1.0], [0.5, 0.0], [0.0, -0.25]], atol=1e-12
    )
    # viser's default 75 deg: the top edge is tan(37.5 deg) above the axis per unit of depth.
    viser = ObserverCamera(position=[0.0, 0.0, 0.0], look_at=[1.0, 0.0, 0.0])
    assert viser.fov_y_deg == DEFAULT_FOV_Y_DEG == 75.0
    top = np.array([[1.0, 0.0, math.tan(math.radians(37.5))]])
    np.testing.assert_allclose(project_to_image(top, viser), [[0.0, 1.0]], atol=1e-12)


def test_a_narrower_field_of_view_magnifies_the_image() -> None:
    wide = ObserverCamera(CAMERA.position, CAMERA.look_at, fov_y_deg=90.0)
    narrow = ObserverCamera(CAMERA.position, CAMERA.look_at, fov_y_deg=2 * math.degrees(0.5))
    ratio = project_to_image(GOALS, narrow) / project_to_image(GOALS, wide)
    np.testing.assert_allclose(ratio, 1.0 / math.tan(0.5))


def test_the_camera_is_frozen_and_read_only() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        CAMERA.fov_y_deg = 10.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        CAMERA.position[0] = 1.0


# --- point position -----------------------------------------------------------------------------


def test_point_position_scores_the_last_points_x_y_distance() -> None:
    row = load_layout("uncluttered-row").positions  # y = -0.06, -0.26, ..., -0.86
    seen = np.array([HOME, row[2] + [0.0, 0.05, 0.3]])  # height is ignored
    distance = np.hypot(*(row[:, :2] - seen[-1, :2]).T)
    np.testing.assert_allclose(
        observer_evidence(seen, row, model="point_position"), -distance, rtol=1e-12
    )
    log_s = point_position_log_scores(seen, row, beta=20.0)
    np.testing.assert_allclose(log_s, -20.0 * distance - logsumexp(-20.0 * distance))
    assert np.argsort(-log_s).tolist() == [2, 1, 3, 0, 4]


def test_point_position_ignores_the_way_there_but_goal_inference_does_not() -> None:
    q = np.array([0.0, 0.3, 0.0])
    from_a_side = np.array([START, [-0.3, 0.1, 0.0], q])
    from_b_side = np.array([START, [0.3, 0.1, 0.0], q])
    np.testing.assert_array_equal(
        point_position_log_scores(from_a_side, GOALS), point_position_log_scores(from_b_side, GOALS)
    )
    np.testing.assert_allclose(goal_log_probabilities(from_a_side, GOALS), np.log([0.5, 0.5]))


def test_point_position_in_the_camera_view_measures_on_the_image() -> None:
    seen = line(START, [-0.1, 0.3, 0.0])
    image = project_to_image(np.vstack([seen[-1:], GOALS]), CAMERA)
    expected = -np.linalg.norm(image[1:] - image[0], axis=1)
    got = observer_evidence(seen, GOALS, model="point_position", view="camera", camera=CAMERA)
    np.testing.assert_allclose(got, expected, rtol=1e-12)


# --- Plackett-Luce rankings ---------------------------------------------------------------------

score_rows = st.lists(
    st.lists(st.floats(-20.0, 20.0), min_size=6, max_size=6), min_size=1, max_size=8
).map(np.array)


@FAST
@given(score_rows, st.integers(1, 6), st.floats(0.01, 10.0), st.integers(0, 2**32 - 1))
def test_every_ranking_is_a_permutation_prefix(scores, size, temperature, seed) -> None:
    ranks = sample_rankings(
        scores, size=size, temperature=temperature, rng=np.random.default_rng(seed)
    )
    assert ranks.shape == (len(scores), size) and np.issubdtype(ranks.dtype, np.integer)
    for row in ranks:
        assert len(set(row.tolist())) == size
        assert all(0 <= g < scores.shape[1] for g in row)


@FAST
@given(
    st.lists(st.integers(-1000, 1000), min_size=2, max_size=8, unique=True),
    st.integers(0, 2**32 - 1),
)
def test_a_vanishing_temperature_gives_the_argmax_order(values, seed) -> None:
    scores = np.array([values], dtype=float) / 100.0  # distinct by at least 0.01
    ranks = sample_rankings(
        scores, size=len(values), temperature=1e-6, rng=np.random.default_rng(seed)
    )
    assert ranks[0].tolist() == np.argsort(-scores[0]).tolist()


@FAST
@given(st.integers(0, 2**32 - 1), st.integers(2, 5))
def test_ruled_out_goals_are_never_ranked(seed, size) -> None:
    scores = np.array([[0.0, -np.inf, 1.0, -np.inf, 2.0, 0.5, -1.0]])
    ranks = sample_rankings(
        np.repeat(scores, 50, axis=0), size=size, rng=np.random.default_rng(seed)
    )
    assert not np.isin(ranks, [1, 3]).any()


def test_rank_one_follows_the_softmax_and_the_temperature() -> None:
    scores = np.log([0.6, 0.3, 0.1])
    rng = np.random.default_rng(5)
    n = 40_000
    rows = np.tile(scores, (n, 1))
    for temperature in (1.0, 2.0):
        first = sample_rankings(rows, size=1, temperature=temperature, rng=rng)[:, 0]
        expected = np.exp(scores / temperature) / np.exp(scores / temperature).sum()
        np.testing.assert_allclose(np.bincount(first, minlength=3) / n, expected, atol=0.01)
    # Plackett-Luce: after 0 is taken, 1 comes second with 0.3 / (0.3 + 0.1).
    ranks = sample_rankings(rows, size=2, rng=rng)
    second = ranks[ranks[:, 0] == 0, 1]
    assert np.mean(second == 1) == pytest.approx(0.75, abs=0.015)


def test_the_same_seed_gives_the_same_rankings() -> None:
    scores = np.random.default_rng(0).normal(size=(20, 7))
    a = sample_rankings(scores, size=4, rng=np.random.default_rng(42))
    b = sample_rankings(scores, size=4, rng=np.random.default_rng(42))
    c = sample_rankings(scores, size=4, rng=np.random.default_rng(43))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


# --- participants -------------------------------------------------------------------------------


def test_default_params_are_the_named_choices() -> None:
    params = ObserverParams()
    assert params.model == "goal_inference" and params.view == "3d"
    assert params.beta_median == DEFAULT_BETA_MEDIAN == 50.0
    assert ObserverParams(view="camera").beta_median == DEFAULT_BETA_MEDIAN_CAMERA
    assert ObserverParams(view="camera", beta_median=3).beta_median == 3.0
    assert params.lapse_rate == DEFAULT_LAPSE_RATE
    with pytest.raises(dataclasses.FrozenInstanceError):
        params.lapse_rate = 0.5  # type: ignore[misc]


def test_betas_are_log_normal_around_the_median() -> None:
    params = ObserverParams(beta_median=20.0, beta_spread=0.5, lapse_rate=0.1)
    people = draw_participants(20_000, params, np.random.default_rng(3))
    assert len(people) == 20_000
    assert np.median(people.beta) == pytest.approx(20.0, rel=0.03)
    assert np.std(np.log(people.beta)) == pytest.approx(0.5, rel=0.03)
    np.testing.assert_array_equal(people.lapse, 0.1)
    same = draw_participants(5, ObserverParams(beta_spread=0.0), np.random.default_rng(0))
    np.testing.assert_array_equal(same.beta, DEFAULT_BETA_MEDIAN)
    again = draw_participants(20_000, params, np.random.default_rng(3))
    np.testing.assert_array_equal(people.beta, again.beta)


# --- seen motions and the batch simulation ------------------------------------------------------


def test_seen_motion_cuts_the_played_path_at_the_section_ends() -> None:
    motion = straight_motion("uncluttered-row", 3)
    seen = seen_motion(motion)
    p, cuts = motion.trajectory.p_base_gripper, motion.trajectory.cuts
    assert len(seen.paths) == len(cuts) == 2
    for path, cut in zip(seen.paths, cuts, strict=True):
        np.testing.assert_array_equal(path, p[: cut.index + 1])
    np.testing.assert_array_equal(seen.goals, motion.request.layout.positions)
    assert seen.target == 2 and seen.camera is None
    full = seen_motion(motion, after_sections=[3], camera=CAMERA)
    np.testing.assert_array_equal(full.paths[0], p)
    assert full.camera is CAMERA


def test_simulated_rankings_have_the_study_shape_and_use_each_motions_goals() -> None:
    row, tools = straight_motion("uncluttered-row", 1), straight_motion("cluttered-tools", 8)
    seen = [seen_motion(row), seen_motion(tools)]
    ranks = simulate_rankings(seen, ObserverParams(lapse_rate=0.5), 300, np.random.default_rng(1))
    assert ranks.shape == (300, 2, 2, 5)
    assert ranks[:, 0].max() < 5 and ranks[:, 1].max() < 20  # padding is never ranked
    assert ranks[:, 1].max() >= 5
    sorted_ranks = np.sort(ranks, axis=-1)
    assert np.all(np.diff(sorted_ranks, axis=-1) > 0)  # no repeats


def test_the_batch_follows_the_single_observer() -> None:
    # One beta for all, no lapses: rank 1 is drawn from goal_log_probabilities itself.
    motion = seen_motion(straight_motion("uncluttered-row", 2))
    params = ObserverParams(beta_spread=0.0, lapse_rate=0.0)
    n = 30_000
    ranks = simulate_rankings([motion], params, n, np.random.default_rng(2), size=3)
    for s, path in enumerate(motion.paths):
        expected = np.exp(goal_log_probabilities(path, motion.goals, beta=params.beta_median))
        np.testing.assert_allclose(
            np.bincount(ranks[:, 0, s, 0], minlength=5) / n, expected, atol=0.012
        )


def test_the_batch_in_the_camera_view_follows_the_single_observer() -> None:
    seen = [seen_of([line(START, [-0.05, 0.25, 0.0])], GOALS)]
    params = ObserverParams(view="camera", beta_spread=0.0, lapse_rate=0.0)
    n = 20_000
    ranks = simulate_rankings(seen, params, n, np.random.default_rng(4), size=1)
    expected = np.exp(
        goal_log_probabilities(
            seen[0].paths[0], GOALS, beta=params.beta_median, view="camera", camera=CAMERA
        )
    )
    assert np.mean(ranks[:, 0, 0, 0] == 0) == pytest.approx(expected[0], abs=0.012)


def test_with_lapse_one_rank_one_is_uniform() -> None:
    motion = seen_motion(straight_motion("uncluttered-row", 5))
    n = 20_000
    ranks = simulate_rankings([motion], ObserverParams(lapse_rate=1.0), n, np.random.default_rng(7))
    for s in range(2):
        np.testing.assert_allclose(np.bincount(ranks[:, 0, s, 0], minlength=5) / n, 0.2, atol=0.012)


def test_given_participants_are_used_as_they_are() -> None:
    motion = seen_motion(straight_motion("uncluttered-row", 4))
    people = Participants(beta=[0.0, 1e6], lapse=[0.0, 0.0])
    ranks = simulate_rankings([motion] * 400, ObserverParams(), people, np.random.default_rng(0))
    assert ranks.shape == (2, 400, 2, 5)
    # An all-knowing observer always ranks by the belief; beta 0 ranks at random.
    assert np.all(ranks[1, :, 1, 0] == 3)
    assert 0.1 < np.mean(ranks[0, :, 1, 0] == 3) < 0.3


def test_simulations_are_reproducible_with_a_seed() -> None:
    seen = [seen_motion(straight_motion("uncluttered-row", t)) for t in (1, 3)]
    a = simulate_rankings(seen, ObserverParams(), 50, np.random.default_rng(11))
    b = simulate_rankings(seen, ObserverParams(), 50, np.random.default_rng(11))
    np.testing.assert_array_equal(a, b)


def test_top1_correct_by_hand() -> None:
    seen = [seen_of([START[None]], GOALS, target=1)]
    ranks = np.array([[[[1, 0]]], [[[0, 1]]]])  # (P=2, M=1, S=1, size=2)
    assert top1_correct(ranks, seen).tolist() == [[[True]], [[False]]]


def test_a_straight_reach_in_the_row_gets_clearer_from_section_to_section() -> None:
    layout = load_layout("uncluttered-row")
    seen = [seen_motion(straight_motion("uncluttered-row", t)) for t in layout.targets]
    ranks = simulate_rankings(seen, ObserverParams(), 2000, np.random.default_rng(0))
    accuracy = top1_correct(ranks, seen).mean(axis=0)  # (M, S)
    assert np.all(accuracy[:, 1] > accuracy[:, 0] + 0.05), accuracy
    assert accuracy[:, 1].mean() > 0.6 and accuracy[:, 0].mean() > 0.2  # above chance (0.2)


# --- every error path ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"seen_path": np.zeros((3, 2))}, r"seen_path must have shape \(K, 3\)"),
        ({"seen_path": np.zeros(3)}, r"seen_path must have shape \(K, 3\)"),
        ({"seen_path": np.zeros((0, 3))}, "seen_path needs at least one point"),
        ({"seen_path": [[0.0, np.nan, 0.0]]}, "seen_path must be finite"),
        ({"seen_path": "abc"}, "seen_path must be a numeric array"),
        ({"goals": np.zeros((2, 4))}, r"goals must have shape \(K, 3\)"),
        ({"goals": [[np.inf, 0.0, 0.0]]}, "goals must be finite"),
        ({"beta": -1.0}, "beta must be >= 0"),
        ({"beta": math.nan}, "beta must be finite"),
        ({"beta": True}, "beta must be a number"),
        ({"prior": [1.0]}, r"prior must have shape \(2,\)"),
        ({"prior": [-1.0, 2.0]}, "prior weights must be >= 0"),
        ({"prior": [0.0, 0.0]}, "prior must have a positive weight"),
        ({"prior": [np.nan, 1.0]}, "prior must be finite"),
        ({"view": "top"}, "unknown view 'top'; valid: 3d, camera"),
        ({"view": "camera"}, "view='camera' needs an ObserverCamera, got NoneType"),
    ],
)
def test_goal_log_probabilities_refuses(kwargs: dict, message: str) -> None:
    args = {"seen_path": line(START, GOAL_A), "goals": GOALS, **kwargs}
    with pytest.raises(ValueError, match=message):
        goal_log_probabilities(**args)


def test_the_other_observer_functions_refuse() -> None:
    with pytest.raises(ValueError, match="unknown model 'oracle'; valid: goal_inference"):
        observer_evidence(line(START, GOAL_A), GOALS, model="oracle")
    with pytest.raises(ValueError, match="unknown view 'side'"):
        observer_evidence(line(START, GOAL_A), GOALS, view="side")
    with pytest.raises(ValueError, match="beta must be >= 0"):
        point_position_log_scores(line(START, GOAL_A), GOALS, beta=-0.1)
    with pytest.raises(ValueError, match="unknown view 'x'"):
        point_position_log_scores(line(START, GOAL_A), GOALS, view="x")
    with pytest.raises(ValueError, match="camera must be an ObserverCamera"):
        project_to_image(GOALS, camera=None)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"points must have shape \(K, 3\)"):
        project_to_image(GOALS[:, :2], CAMERA)
    with pytest.raises(ValueError, match="a point lies behind the camera"):
        project_to_image(CAMERA.position[None] - (CAMERA.look_at - CAMERA.position), CAMERA)
    with pytest.raises(ValueError, match="a point lies behind the camera"):
        project_to_image(CAMERA.position[None], CAMERA)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"position": [0.0, 0.0]}, r"camera position must have shape \(3,\)"),
        ({"look_at": [0.0, np.nan, 0.0]}, "camera look_at must be finite"),
        ({"look_at": [0.0, 1.2, 0.6]}, "camera position and look_at must differ"),
        ({"look_at": [0.0, 1.2, -1.0]}, "must not look straight up or down"),
        ({"fov_y_deg": 0.0}, "fov_y_deg must lie strictly between 0 and 180"),
        ({"fov_y_deg": 180.0}, "fov_y_deg must lie strictly between 0 and 180"),
        ({"fov_y_deg": math.inf}, "fov_y_deg must be finite"),
        ({"fov_y_deg": "75"}, "fov_y_deg must be a number"),
    ],
)
def test_a_bad_camera_is_refused(kwargs: dict, message: str) -> None:
    args = {"position": [0.0, 1.2, 0.6], "look_at": [0.0, 0.2, 0.0], **kwargs}
    with pytest.raises(ValueError, match=message):
        ObserverCamera(**args)


@pytest.mark.parametrize(
    ("scores", "kwargs", "message"),
    [
        (np.zeros(3), {}, r"log_scores must have shape \(P, G\)"),
        (np.zeros((2, 0)), {"size": 1}, r"log_scores must have shape \(P, G\) with G >= 1"),
        ([[0.0, np.nan]], {"size": 1}, "log_scores must not be NaN or \\+inf"),
        ([[0.0, np.inf]], {"size": 1}, "log_scores must not be NaN or \\+inf"),
        (np.zeros((2, 3)), {"size": 4}, "size must be at most the number of goals 3, got 4"),
        (np.zeros((2, 3)), {"size": 0}, "size must be at least 1"),
        (np.zeros((2, 3)), {"size": 1.5}, "size must be an integer"),
        ([[0.0, -np.inf, 0.0]], {"size": 3}, "at least size = 3 goals not ruled out"),
        (np.zeros((2, 3)), {"size": 2, "temperature": 0.0}, "temperature must be > 0"),
        (np.zeros((2, 3)), {"size": 2, "temperature": -1.0}, "temperature must be > 0"),
        (np.zeros((2, 3)), {"size": 2, "rng": 42}, "rng must be a numpy.random.Generator"),
    ],
)
def test_sample_rankings_refuses(scores, kwargs: dict, message: str) -> None:
    args = {"rng": np.random.default_rng(0), **kwargs}
    with pytest.raises(ValueError, match=message):
        sample_rankings(scores, **args)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"model": "oracle"}, "unknown model 'oracle'"),
        ({"view": "vr"}, "unknown view 'vr'"),
        ({"beta_median": 0.0}, "beta_median must be > 0"),
        ({"beta_median": -3.0}, "beta_median must be > 0"),
        ({"beta_spread": -0.1}, "beta_spread must be >= 0"),
        ({"lapse_rate": -0.01}, r"lapse_rate must lie in \[0, 1\]"),
        ({"lapse_rate": 1.01}, r"lapse_rate must lie in \[0, 1\]"),
        ({"lapse_rate": math.nan}, "lapse_rate must be finite"),
        ({"temperature": 0.0}, "temperature must be > 0"),
    ],
)
def test_bad_observer_params_are_refused(kwargs: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        ObserverParams(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"beta": [[1.0]]}, r"beta must have shape \(P,\) with P >= 1"),
        ({"beta": []}, r"beta must have shape \(P,\) with P >= 1"),
        ({"lapse": [0.0, 0.0]}, r"lapse must have shape \(1,\) like beta"),
        ({"beta": [-1.0]}, "beta must be finite and >= 0"),
        ({"beta": [np.nan]}, "beta must be finite and >= 0"),
        ({"lapse": [1.5]}, r"lapse must lie in \[0, 1\]"),
        ({"lapse": [-0.5]}, r"lapse must lie in \[0, 1\]"),
    ],
)
def test_bad_participants_are_refused(kwargs: dict, message: str) -> None:
    args = {"beta": [1.0], "lapse": [0.0], **kwargs}
    with pytest.raises(ValueError, match=message):
        Participants(**args)


def test_draw_participants_refuses() -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="n must be at least 1"):
        draw_participants(0, ObserverParams(), rng)
    with pytest.raises(ValueError, match="n must be an integer"):
        draw_participants(2.0, ObserverParams(), rng)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="params must be ObserverParams"):
        draw_participants(2, {"model": "goal_inference"}, rng)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="rng must be a numpy.random.Generator"):
        draw_participants(2, ObserverParams(), np.random.RandomState(0))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"paths": ()}, "a seen motion needs at least one seen path"),
        ({"paths": (np.zeros((2, 2)),)}, r"paths\[0\] must have shape \(K, 3\)"),
        ({"goals": np.zeros((0, 3))}, "goals needs at least one point"),
        ({"target": 2}, r"target must lie in 0..1, got 2"),
        ({"target": -1}, r"target must lie in 0..1, got -1"),
        ({"target": True}, "target must be an integer goal index"),
        ({"camera": "front"}, "camera must be an ObserverCamera or None"),
    ],
)
def test_a_bad_seen_motion_is_refused(kwargs: dict, message: str) -> None:
    args = {"paths": (line(START, GOAL_A),), "goals": GOALS, "target": 0, **kwargs}
    with pytest.raises(ValueError, match=message):
        SeenMotion(**args)


def test_seen_motion_refuses() -> None:
    motion = straight_motion("uncluttered-row", 1)
    with pytest.raises(ValueError, match="motion must be a planners.Motion"):
        seen_motion("row 1")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="after_sections must name at least one section"):
        seen_motion(motion, after_sections=[])
    with pytest.raises(ValueError, match=r"section number must lie in 1..3, got 4"):
        seen_motion(motion, after_sections=[4])


def test_simulate_rankings_refuses() -> None:
    rng = np.random.default_rng(0)
    two = seen_of([line(START, GOAL_A)], GOALS)
    params = ObserverParams()
    with pytest.raises(ValueError, match="seen must hold at least one SeenMotion"):
        simulate_rankings([], params, 3, rng)
    with pytest.raises(ValueError, match="seen must hold SeenMotion instances"):
        simulate_rankings([GOALS], params, 3, rng)  # type: ignore[list-item]
    both = seen_of([line(START, GOAL_A), line(START, GOAL_B)], GOALS)
    with pytest.raises(ValueError, match=r"the same number of seen paths, got \[1, 2\]"):
        simulate_rankings([two, both], params, 3, rng, size=1)
    with pytest.raises(ValueError, match="params must be ObserverParams"):
        simulate_rankings([two], None, 3, rng, size=1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="size must be at most the fewest goals of a motion, 2"):
        simulate_rankings([two], params, 3, rng)  # default size 5 > 2 goals
    with pytest.raises(ValueError, match="size must be at least 1"):
        simulate_rankings([two], params, 3, rng, size=0)
    with pytest.raises(ValueError, match="rng must be a numpy.random.Generator"):
        simulate_rankings([two], params, 3, 0, size=1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="participants must be a count or Participants"):
        simulate_rankings([two], params, "ten", rng, size=1)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n must be at least 1"):
        simulate_rankings([two], params, 0, rng, size=1)
    blind = SeenMotion(paths=two.paths, goals=GOALS, target=0)
    with pytest.raises(ValueError, match="view='camera' needs a camera, seen motion 0 has none"):
        simulate_rankings([blind], ObserverParams(view="camera"), 3, rng, size=1)


def test_top1_correct_refuses() -> None:
    seen = [seen_of([START[None]], GOALS)]
    with pytest.raises(ValueError, match=r"rankings must have shape \(P, 1, S, size\)"):
        top1_correct(np.zeros((2, 2, 1, 1), dtype=int), seen)
    with pytest.raises(ValueError, match=r"rankings must have shape \(P, 1, S, size\)"):
        top1_correct(np.zeros((2, 1, 1), dtype=int), seen)
    with pytest.raises(ValueError, match="seen must hold SeenMotion instances"):
        top1_correct(np.zeros((2, 1, 1, 1), dtype=int), [GOALS])  # type: ignore[list-item]
