"""Potential-field planner: hand-built cases, properties, a loop reference, errors."""

from __future__ import annotations

import math
import timeit

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from planners.baxter import Q_HOME_RIGHT, load_baxter
from planners.layouts import load_layout
from planners.potential_field import (
    GOAL_TOLERANCE,
    MAX_POINTS,
    SMOOTHER_MIN_SPACING,
    UNCONVERGED_CHOICES,
    PotentialFieldError,
    PotentialFieldParams,
    plan_potential_field,
    plan_potential_field_result,
)
from planners.straight import plan_straight_line

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
HOME = np.array([0.22372189, -0.64654055, 0.07291994])  # FK of Q_HOME_RIGHT (checked below)
TABLE_Z = -0.15
CLUTTER_XI = 0.06
ON_SEGMENT_TOL = 1e-3  # m


# --- helpers -------------------------------------------------------------------------------------


def xy_clearance(path: np.ndarray, objects: np.ndarray) -> float:
    """Smallest x-y distance between the polyline ``path`` (its segments) and any object."""
    a, b = path[:-1, :2], path[1:, :2]
    ab = b - a
    ab2 = np.maximum((ab * ab).sum(axis=1), 1e-300)
    best = math.inf
    for q in objects[:, :2]:
        t = np.clip(((q - a) * ab).sum(axis=1) / ab2, 0.0, 1.0)
        best = min(best, float(np.linalg.norm(a + t[:, None] * ab - q, axis=1).min()))
    return best


def lateral_offsets(path: np.ndarray, start: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Signed x-y distance of each point from the start-target line (left positive)."""
    d = (target - start)[:2]
    d = d / np.linalg.norm(d)
    rel = path[:, :2] - start[:2]
    return rel[:, 1] * d[0] - rel[:, 0] * d[1]


def distance_to_segment(path: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip((path - a) @ ab / (ab @ ab), 0.0, 1.0)
    return np.linalg.norm(path - (a + t[:, None] * ab), axis=1)


def reference_plan(start, target, obstacles, xi, **kw):
    """Straightforward loop version of the spec (per obstacle, per step), for cross-checking."""
    p = PotentialFieldParams(**kw)
    s = np.asarray(start, float)

    def psi(o, goal):
        line = goal[:2] - s[:2]
        rel = o[:2] - s[:2]
        dist = math.hypot(*rel)
        if math.hypot(*line) == 0:
            return 0.0
        if dist == 0:
            return 1.0
        d_perp = abs(rel[0] * line[1] - rel[1] * line[0]) / math.hypot(*line)
        return 1 - math.asin(min(d_perp / dist, 1.0)) / (math.pi / 2)

    def descend(a, goal):
        pts = [np.array(a, float)]
        H = abs(a[2] - goal[2]) - p.height_margin
        while np.linalg.norm(goal - pts[-1]) > p.goal_tolerance and len(pts) < p.max_points:
            x = pts[-1]
            rep = np.zeros(3)
            for o in obstacles:
                rho, rho0 = math.dist(x[:2], o[:2]), math.dist(o[:2], goal[:2])
                if rho0 > 0 and rho <= rho0:
                    rep[:2] += (
                        psi(o, goal)
                        * p.planar_gain
                        * (1 - xi)
                        * (1 / rho0 - 1 / rho)
                        * (x[:2] - o[:2])
                        / rho
                    )
                if H > 0 and x[2] < a[2]:
                    r = min(math.dist(o, goal), H)
                    half = math.sqrt(H * H - r * r)
                    f1, f2 = o - [0, 0, half], o + [0, 0, half]
                    rho = math.dist(x, f1) + math.dist(x, f2)
                    rho0 = min(math.dist(goal, f1) + math.dist(goal, f2), 2 * H)
                    if rho <= rho0:
                        rep[2] += (
                            p.vertical_gain * (1 / rho0 - 1 / rho) * (2 * x - f1 - f2)[2] / rho
                        )
            pts.append(x - p.k_update * ((1 - xi) * rep + p.k_attract * (x - goal)))
        return pts

    raw = descend(s, target)
    maxima = [
        raw[i]
        for i in range(1, len(raw) - 1)
        if raw[i - 1][2] <= raw[i][2] and raw[i + 1][2] <= raw[i][2]
    ]
    waypoints = [s, *maxima, np.array(target, float)]
    path = []
    for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
        path += descend(a, b)
    path.append(np.array(target, float))
    z_low = math.inf
    for q in path:
        z_low = min(z_low, q[2])
        q[2] = max(z_low, target[2])
    removed = True
    while removed:
        removed, i = False, 1
        while i < len(path) - 1:
            if math.dist(path[i - 1], path[i]) + math.dist(path[i], path[i + 1]) < 0.03:
                del path[i]  # drop i; the old i + 1 (now at i) is skipped
                removed = True
            i += 1
    return np.array(path)


def table_scene(draw, n_max: int = 12):
    """Start above a table, target and objects on it, objects at least 6 cm apart (cube size)."""
    coord_x = st.floats(0.30, 0.85)
    coord_y = st.floats(-0.95, 0.10)
    start = np.array([draw(st.floats(0.15, 0.6)), draw(coord_y), draw(st.floats(-0.05, 0.25))])
    placed = [np.array([draw(coord_x), draw(coord_y), TABLE_Z])]
    for _ in range(draw(st.integers(0, n_max))):
        q = np.array([draw(coord_x), draw(coord_y), TABLE_Z])
        if all(np.linalg.norm(q[:2] - o[:2]) >= 0.06 for o in placed):
            placed.append(q)
    xi = draw(st.floats(0.01, 1.0))
    return start, placed[0], np.array(placed[1:]).reshape(-1, 3), xi


scenes = st.composite(table_scene)()


@pytest.fixture(scope="module")
def row():
    return load_layout("uncluttered_row").positions


def clutter_scene():
    """A one-sided cluster of 12 objects 4-14 cm left of the line, 3 more 12 cm right of it."""
    start, target = HOME.copy(), np.array([0.70, -0.30, TABLE_Z])
    d = (target - start)[:2]
    left = np.array([-d[1], d[0]]) / np.linalg.norm(d)
    xy = [
        start[:2] + t * d + off * left for t in (0.3, 0.45, 0.6, 0.75) for off in (0.04, 0.09, 0.14)
    ]
    xy += [start[:2] + t * d - 0.12 * left for t in (0.35, 0.55, 0.75)]
    obstacles = np.array([[x, y, TABLE_Z] for x, y in xy])
    return start, target, obstacles


# --- hand-built cases ----------------------------------------------------------------------------


def test_home_start_matches_baxter_fk():
    np.testing.assert_allclose(load_baxter().fk(Q_HOME_RIGHT)[:3, 3], HOME, atol=1e-7)


def test_defaults_are_the_published_values():
    p = PotentialFieldParams()
    assert (p.k_update, p.k_attract, p.planar_gain, p.vertical_gain) == (0.2, 0.45, 0.025, 0.03)
    assert (p.height_margin, p.goal_tolerance, p.max_points) == (0.005, 0.01, 300)
    assert p.smoother_min_spacing == 0.03
    assert (p.smooth, p.strict_local_maxima, p.monotone_height) == (True, False, True)
    assert p.on_unconverged == "error"


@pytest.mark.parametrize("xi", [1.0, 0.5, CLUTTER_XI])
def test_row_paths_reach_every_object(row, xi):
    for k, target in enumerate(row):
        path = plan_potential_field(HOME, target, np.delete(row, k, axis=0), xi=xi)
        assert path.ndim == 2 and path.shape[1] == 3 and len(path) >= 2
        assert np.array_equal(path[0], HOME)
        assert np.array_equal(path[-1], target)
        assert np.all(np.diff(path[:, 2]) <= 0.0)


def test_first_step_by_hand():
    # s = 0, g = (1, 0, 0), o = (0.1, 0.1, 0): d_perp = 0.1, |o - s|_xy = 0.1 sqrt 2, so
    # psi = 1 - asin(1 / sqrt 2) / (pi / 2) = 1/2; H < 0, so no vertical term.
    start, target, obs = np.zeros(3), np.array([1.0, 0.0, 0.0]), np.array([[0.1, 0.1, 0.0]])
    xi, rho, rho0 = 0.5, math.sqrt(0.02), math.sqrt(0.82)
    grad_xy = 0.5 * 0.025 * (1 - xi) * (1 / rho0 - 1 / rho) * np.array([-0.1, -0.1]) / rho
    step = -0.2 * ((1 - xi) * np.r_[grad_xy, 0.0] + 0.45 * (start - target))
    path = plan_potential_field(
        start, target, obs, xi=xi, smooth=False, max_points=2, on_unconverged="append"
    )
    np.testing.assert_allclose(path[1], start + step, rtol=0, atol=1e-15)
    assert path[1, 1] < 0.0  # pushed away from the object (which is at +y)
    np.testing.assert_array_equal(path[2], target)


def test_vertical_term_lifts_the_path_over_objects():
    start, target = np.array([0.2, 0.0, 0.1]), np.array([0.8, 0.0, TABLE_Z])
    obs = np.array([[0.5, 0.05, TABLE_Z], [0.45, -0.06, TABLE_Z]])
    kw = dict(xi=0.05, smooth=False, planar_gain=0.0)
    lifted = plan_potential_field(start, target, obs, **kw)
    plain = plan_potential_field(start, target, obs, vertical_gain=0.0, **kw)
    n = min(len(lifted), len(plain)) - 1
    assert np.all(lifted[:n, 2] >= plain[:n, 2]) and np.any(lifted[:n, 2] > plain[:n, 2])
    np.testing.assert_array_equal(lifted[:n, :2], plain[:n, :2])  # z only


def test_row_matches_loop_reference(row):
    for xi in (0.06, 0.4):
        for k, target in enumerate(row):
            obs = np.delete(row, k, axis=0)
            got = plan_potential_field(HOME, target, obs, xi=xi)
            np.testing.assert_allclose(got, reference_plan(HOME, target, obs, xi), atol=1e-9)


@pytest.mark.parametrize("seed", range(12))
def test_random_scenes_match_loop_reference(seed):
    rng = np.random.default_rng(seed)
    start = np.array([rng.uniform(0.2, 0.5), rng.uniform(-0.8, 0.0), rng.uniform(0.0, 0.2)])
    target = np.array([rng.uniform(0.5, 0.8), rng.uniform(-0.8, 0.0), TABLE_Z])
    m = int(rng.integers(1, 10))
    obs = np.c_[rng.uniform(0.3, 0.8, m), rng.uniform(-0.8, 0.0, m), np.full(m, TABLE_Z)]
    obs = obs[np.linalg.norm(obs[:, :2] - target[:2], axis=1) > 0.1]
    xi = float(rng.uniform(0.02, 0.9))
    try:
        got = plan_potential_field(start, target, obs, xi=xi)
    except PotentialFieldError:
        pytest.skip("stuck in a local minimum; covered by test_stuck_descent_*")
    np.testing.assert_allclose(got, reference_plan(start, target, obs, xi), atol=1e-9)


def test_bump_is_replanned_and_height_never_rises():
    # Two objects next to the line: their ellipsoids push the raw path up, a local z-maximum.
    start, target = np.array([0.2, 0.0, 0.1]), np.array([0.8, 0.0, -0.15])
    obs = np.array([[0.5, 0.08, -0.15], [0.45, -0.1, -0.15]])
    raw = plan_potential_field(start, target, obs, xi=0.05, smooth=False)
    assert np.any(np.diff(raw[:, 2]) > 0), "scene must produce an upward bump"
    path = plan_potential_field(start, target, obs, xi=0.05)
    assert np.all(np.diff(path[:, 2]) <= 0.0)
    np.testing.assert_allclose(path, reference_plan(start, target, obs, 0.05), atol=1e-9)


def test_clutter_bends_path_away_and_gains_clearance():
    start, target, obs = clutter_scene()
    pf = plan_potential_field(start, target, obs, xi=CLUTTER_XI)
    straight = plan_straight_line(start, target, 50)
    pf_dev = float(np.abs(lateral_offsets(pf, start, target)).max())
    straight_dev = float(np.abs(lateral_offsets(straight, start, target)).max())
    pf_clear, straight_clear = xy_clearance(pf, obs), xy_clearance(straight, obs)
    print(
        f"\nclutter ({len(obs)} objects, xi={CLUTTER_XI}): max lateral deviation "
        f"PF {pf_dev:.4f} m, straight {straight_dev:.4f} m; min x-y clearance "
        f"PF {pf_clear:.4f} m, straight {straight_clear:.4f} m"
    )
    assert pf_clear > straight_clear + 0.02
    assert pf_dev > 0.05
    # It bends to the side away from the 12-object cluster (negative = right of the line).
    assert lateral_offsets(pf, start, target).min() < -0.05


def test_points_keep_the_smoother_spacing(row):
    for xi in (1.0, CLUTTER_XI):
        path = plan_potential_field(HOME, row[0], row[1:], xi=xi)
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        assert np.all(seg[:-1] + seg[1:] >= SMOOTHER_MIN_SPACING)


def test_unsmoothed_path_is_the_raw_descent(row):
    raw = plan_potential_field(HOME, row[2], np.delete(row, 2, axis=0), xi=0.3, smooth=False)
    assert np.linalg.norm(raw[-2] - row[2]) <= GOAL_TOLERANCE < np.linalg.norm(raw[-3] - row[2])
    assert np.array_equal(raw[-1], row[2])
    assert len(raw) <= MAX_POINTS + 1


def test_start_within_tolerance_gives_two_points():
    target = np.array([0.5, 0.0, 0.0])
    path = plan_potential_field(target + [0.005, 0, 0], target, np.empty((0, 3)), xi=0.5)
    np.testing.assert_array_equal(path, [target + [0.005, 0, 0], target])


def test_target_below_start_vertical_line():
    # Same x-y: psi = 0 (no planar push); the path goes straight down.
    start, target = np.array([0.5, -0.3, 0.1]), np.array([0.5, -0.3, TABLE_Z])
    obs = np.array([[0.6, -0.3, TABLE_Z], [0.5, -0.2, TABLE_Z]])
    path = plan_potential_field(start, target, obs, xi=0.05)
    np.testing.assert_allclose(path[:, :2], np.tile(start[:2], (len(path), 1)), atol=1e-12)


def test_object_at_target_xy_and_above_start_xy_are_finite():
    start, target = np.array([0.3, -0.3, 0.1]), np.array([0.6, -0.3, TABLE_Z])
    obs = np.array([[0.6, -0.3, TABLE_Z], [0.3, -0.3, TABLE_Z], [0.3, -0.3, 0.1]])
    path = plan_potential_field(start, target, obs, xi=0.5, on_unconverged="append")
    assert np.all(np.isfinite(path)) and np.array_equal(path[-1], target)


def test_start_level_with_target_has_no_vertical_push():
    start, target = np.array([0.3, -0.6, TABLE_Z]), np.array([0.7, -0.3, TABLE_Z])
    obs = np.array([[0.5, -0.35, TABLE_Z], [0.45, -0.6, TABLE_Z]])
    path = plan_potential_field(start, target, obs, xi=0.1)
    np.testing.assert_array_equal(path[:, 2], TABLE_Z)


def test_strict_local_maxima_on_flat_path():
    start, target = np.array([0.3, -0.6, TABLE_Z]), np.array([0.7, -0.3, TABLE_Z])
    flat = plan_potential_field(start, target, [], xi=0.5, smoother_min_spacing=0.0)
    strict = plan_potential_field(
        start, target, [], xi=0.5, smoother_min_spacing=0.0, strict_local_maxima=True
    )
    assert len(flat) > len(strict)  # every flat point re-planned as its own leg ...
    for path in (flat, strict):  # ... but both stay on the same line
        assert distance_to_segment(path, start, target).max() < 1e-12


def test_monotone_height_only_touches_z():
    start, target = np.array([0.2, 0.0, 0.1]), np.array([0.8, 0.0, -0.15])
    obs = np.array([[0.5, 0.08, -0.15], [0.45, -0.1, -0.15]])
    kw = dict(xi=0.05, smoother_min_spacing=0.0)
    on = plan_potential_field(start, target, obs, **kw)
    off = plan_potential_field(start, target, obs, monotone_height=False, **kw)
    np.testing.assert_array_equal(on[:, :2], off[:, :2])
    assert np.all(on[:, 2] <= off[:, 2])


# --- stuck descents ------------------------------------------------------------------------------


def stuck_scene():
    # An object right on the line, with the attraction and planar push balancing behind it.
    return np.array([0.2, 0.0, 0.1]), np.array([0.8, 0.0, TABLE_Z]), np.array([[0.6, 0.0, TABLE_Z]])


def test_stuck_descent_raises():
    start, target, obs = stuck_scene()
    with pytest.raises(PotentialFieldError, match="local minimum"):
        plan_potential_field(start, target, obs, xi=0.05)


def test_stuck_descent_error_names_the_target():
    start, target, obs = stuck_scene()
    with pytest.raises(PotentialFieldError, match=r"target \[0\.8, 0\.0, -0\.15\]"):
        plan_potential_field(start, target, obs, xi=0.05, on_unconverged="error")


def test_the_old_raise_name_is_gone():
    with pytest.raises(ValueError, match="on_unconverged must be one of"):
        PotentialFieldParams(on_unconverged="raise")
    assert UNCONVERGED_CHOICES == ("stop", "append", "error")


@pytest.mark.parametrize("smooth", [True, False])
def test_stuck_descent_stop_ends_where_it_stopped(smooth):
    start, target, obs = stuck_scene()
    result = plan_potential_field_result(
        start, target, obs, xi=0.05, on_unconverged="stop", smooth=smooth
    )
    path = result.path
    assert not result.converged
    assert np.array_equal(path[0], start)
    assert result.end_error == pytest.approx(np.linalg.norm(path[-1] - target))
    assert result.end_error > GOAL_TOLERANCE  # short of the target: nothing appended
    np.testing.assert_array_equal(path[-1], result.stuck_at[-1])
    appended = plan_potential_field(
        start, target, obs, xi=0.05, on_unconverged="append", smooth=smooth
    )
    # "append" is "stop" plus the straight segment to the target
    assert np.array_equal(appended[-1], target)
    assert len(appended) >= len(path)


def test_converged_result_reports_converged(row):
    result = plan_potential_field_result(HOME, row[2], np.delete(row, 2, axis=0), xi=0.5)
    assert result.converged and result.end_error == 0.0 and result.stuck_at.shape == (0, 3)
    for mode in UNCONVERGED_CHOICES:  # the mode only matters for stuck descents
        again = plan_potential_field(
            HOME, row[2], np.delete(row, 2, axis=0), xi=0.5, on_unconverged=mode
        )
        assert np.array_equal(again, result.path)


def test_stuck_descent_append_ends_at_target():
    start, target, obs = stuck_scene()
    path = plan_potential_field(start, target, obs, xi=0.05, on_unconverged="append")
    assert np.array_equal(path[-1], target)
    assert np.linalg.norm(path[-2] - target) > GOAL_TOLERANCE  # the straight jump at the end


# --- properties ----------------------------------------------------------------------------------


@FAST
@given(scenes)
def test_paths_end_at_target(scene):
    start, target, obs, xi = scene
    try:
        path = plan_potential_field(start, target, obs, xi=xi)
        raw = plan_potential_field(start, target, obs, xi=xi, smooth=False)
    except PotentialFieldError:
        event("stuck in a local minimum")
        path = plan_potential_field(start, target, obs, xi=xi, on_unconverged="append")
        assert np.array_equal(path[0], start) and np.array_equal(path[-1], target)
        return
    assert np.array_equal(path[0], start) and np.array_equal(path[-1], target)
    assert np.linalg.norm(raw[-2] - target) <= GOAL_TOLERANCE  # the descent itself got there
    assert np.all(np.isfinite(path))


@FAST
@given(scenes)
def test_height_never_increases_after_smoothing(scene):
    start, target, obs, xi = scene
    path = plan_potential_field(start, target, obs, xi=xi, on_unconverged="append")
    assert np.all(np.diff(path[:, 2]) <= 0.0)
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    assert np.all(seg[:-1] + seg[1:] >= SMOOTHER_MIN_SPACING)


@FAST
@given(scenes)
def test_xi_one_is_straight(scene):
    start, target, obs, _ = scene
    path = plan_potential_field(start, target, obs, xi=1.0)
    assert distance_to_segment(path, start, target).max() < ON_SEGMENT_TOL


@FAST
@given(scenes)
def test_no_obstacles_is_straight(scene):
    start, target, _, xi = scene
    for empty in (np.empty((0, 3)), []):
        path = plan_potential_field(start, target, empty, xi=xi)
        assert distance_to_segment(path, start, target).max() < ON_SEGMENT_TOL


@FAST
@given(scenes, st.randoms(use_true_random=False))
def test_obstacle_order_does_not_matter(scene, rnd):
    start, target, obs, xi = scene
    order = list(range(len(obs)))
    rnd.shuffle(order)
    kw = dict(xi=xi, on_unconverged="append")
    a = plan_potential_field(start, target, obs, **kw)
    b = plan_potential_field(start, target, obs[order], **kw)
    assert np.array_equal(a, b)


@pytest.mark.parametrize("shift", [(0.3, -0.2, 0.1), (-1.0, 2.0, 0.0), (0.0, 0.0, -0.5)])
def test_translation_invariance(row, shift):
    shift = np.array(shift)
    scenes_ = [(HOME, row[k], np.delete(row, k, axis=0)) for k in range(5)]
    scenes_.append(clutter_scene())
    for start, target, obs in scenes_:
        a = plan_potential_field(start, target, obs, xi=CLUTTER_XI)
        b = plan_potential_field(start + shift, target + shift, obs + shift, xi=CLUTTER_XI)
        assert a.shape == b.shape
        np.testing.assert_allclose(b - shift, a, atol=1e-9)


def test_pure(row):
    start, target, obs = HOME.copy(), row[1].copy(), np.delete(row, 1, axis=0)
    copies = start.copy(), target.copy(), obs.copy()
    a = plan_potential_field(start, target, obs, xi=CLUTTER_XI)
    b = plan_potential_field(start, target, obs, xi=CLUTTER_XI)
    assert np.array_equal(a, b)
    for before, after in zip(copies, (start, target, obs), strict=True):
        assert np.array_equal(before, after)
    a[:] = 0.0  # the result is a fresh array
    assert np.array_equal(b, plan_potential_field(start, target, obs, xi=CLUTTER_XI))


# --- errors --------------------------------------------------------------------------------------

GOOD = dict(start=[0.2, -0.6, 0.07], target=[0.5, -0.3, TABLE_Z], obstacles=[[0.5, -0.5, TABLE_Z]])


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("start", [0.0, 0.0], r"start must have shape \(3,\)"),
        ("start", [[0.0, 0.0, 0.0]], r"start must have shape \(3,\)"),
        ("start", [0.0, math.nan, 0.0], "start must be finite"),
        ("start", [0.0, math.inf, 0.0], "start must be finite"),
        ("target", [0.0, 0.0, 0.0, 0.0], r"target must have shape \(3,\)"),
        ("target", [0.0, 0.0, -math.inf], "target must be finite"),
        ("obstacles", [0.5, -0.5, TABLE_Z], r"obstacles must have shape \(M, 3\)"),
        ("obstacles", [[0.5, -0.5]], r"obstacles must have shape \(M, 3\)"),
        ("obstacles", np.zeros((2, 3, 1)), r"obstacles must have shape \(M, 3\)"),
        ("obstacles", [[0.5, math.nan, TABLE_Z]], "obstacles must be finite"),
    ],
)
def test_bad_points(field, value, message):
    args = {**GOOD, field: value}
    with pytest.raises(ValueError, match=message):
        plan_potential_field(args["start"], args["target"], args["obstacles"], xi=0.5)


@pytest.mark.parametrize(
    ("xi", "message"),
    [
        (True, "xi must be a number"),
        ("0.5", "xi must be a number"),
        (None, "xi must be a number"),
        (math.nan, "xi must be finite"),
        (math.inf, "xi must be finite"),
        (0.0, r"xi must lie in \(0, 1\]"),
        (-0.1, r"xi must lie in \(0, 1\]"),
        (1.0000001, r"xi must lie in \(0, 1\]"),
    ],
)
def test_bad_xi(xi, message):
    with pytest.raises(ValueError, match=message):
        plan_potential_field(GOOD["start"], GOOD["target"], GOOD["obstacles"], xi=xi)


def test_start_equal_to_target():
    with pytest.raises(ValueError, match="start and target must differ"):
        plan_potential_field(GOOD["target"], GOOD["target"], GOOD["obstacles"], xi=0.5)


def test_input_checks_come_before_parameter_checks():
    with pytest.raises(ValueError, match="xi must lie"):
        plan_potential_field(GOOD["start"], GOOD["target"], [], xi=2.0, bogus=1)


def test_unknown_parameter_lists_valid_ones():
    with pytest.raises(ValueError, match="unknown potential-field parameter") as info:
        plan_potential_field(GOOD["start"], GOOD["target"], [], xi=0.5, k_attr=0.4)
    assert "k_attr" in str(info.value)
    for name in ("k_update", "k_attract", "planar_gain", "smoother_min_spacing", "on_unconverged"):
        assert name in str(info.value)


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("k_update", 0.0, "k_update must be > 0"),
        ("k_update", -0.2, "k_update must be > 0"),
        ("k_update", math.nan, "k_update must be a finite number"),
        ("k_update", "0.2", "k_update must be a finite number"),
        ("k_attract", 0.0, "k_attract must be > 0"),
        ("k_attract", True, "k_attract must be a finite number"),
        ("k_attract", 20.0, r"k_update \* k_attract must be < 2"),
        ("planar_gain", -0.01, "planar_gain must be >= 0"),
        ("planar_gain", math.inf, "planar_gain must be a finite number"),
        ("vertical_gain", -0.01, "vertical_gain must be >= 0"),
        ("height_margin", -0.001, "height_margin must be >= 0"),
        ("goal_tolerance", 0.0, "goal_tolerance must be > 0"),
        ("goal_tolerance", None, "goal_tolerance must be a finite number"),
        ("max_points", 1, "max_points must be >= 2"),
        ("max_points", 300.0, "max_points must be an integer"),
        ("max_points", True, "max_points must be an integer"),
        ("smoother_min_spacing", -0.03, "smoother_min_spacing must be >= 0"),
        ("smooth", 1, "smooth must be a bool"),
        ("strict_local_maxima", "yes", "strict_local_maxima must be a bool"),
        ("monotone_height", None, "monotone_height must be a bool"),
        ("on_unconverged", "ignore", "on_unconverged must be one of"),
        ("distance_floor", 0.0, "distance_floor must be > 0"),
    ],
)
def test_bad_parameter_values(name, value, message):
    with pytest.raises(ValueError, match=message):
        PotentialFieldParams(**{name: value})
    with pytest.raises(ValueError, match=message):
        plan_potential_field(GOOD["start"], GOOD["target"], [], xi=0.5, **{name: value})


def test_params_are_frozen_and_normalised():
    p = PotentialFieldParams(k_update=np.float64(0.1), max_points=np.int64(50), smooth=np.True_)
    assert type(p.k_update) is float and type(p.max_points) is int and p.smooth is True
    with pytest.raises(AttributeError):
        p.k_update = 0.3  # type: ignore[misc]


# --- timing helper (not a test: no timed asserts) ------------------------------------------------


def bench(number: int = 200) -> dict[str, float]:
    """Mean milliseconds per path on the 5-object row from the home start, xi = 1 and 0.06."""
    positions = load_layout("uncluttered_row").positions
    out = {}
    for xi in (1.0, CLUTTER_XI):
        cases = [(positions[k], np.delete(positions, k, axis=0)) for k in range(len(positions))]
        seconds = timeit.timeit(
            lambda xi=xi, cases=cases: [plan_potential_field(HOME, g, o, xi=xi) for g, o in cases],
            number=number,
        )
        out[f"xi={xi}"] = 1e3 * seconds / (number * len(cases))
    return out


if __name__ == "__main__":
    for key, ms in bench().items():
        print(f"{key}: {ms:.3f} ms per path")


def test_a_stall_threshold_stops_a_stuck_descent_early() -> None:
    # An object right in front of the target traps the descent in a local minimum.
    start, target = np.array([0.0, 0.0, 0.2]), np.array([0.4, 0.0, 0.0])
    obstacles = np.array([[0.3, 0.0, 0.0], [0.3, 0.03, 0.0], [0.3, -0.03, 0.0]])
    published = plan_potential_field(
        start, target, obstacles, xi=0.05, on_unconverged="append", smooth=False
    )
    early = plan_potential_field(
        start, target, obstacles, xi=0.05, on_unconverged="append", smooth=False, stall_step=1e-6
    )
    assert len(early) < len(published) == MAX_POINTS + 1  # 300 descent points + the target
    np.testing.assert_allclose(early[-1], target)
    assert np.linalg.norm(early[-2] - published[-2]) < 1e-4  # stopped at the same minimum
    with pytest.raises(ValueError, match="stall_step must be >= 0"):
        plan_potential_field(start, target, obstacles, xi=0.05, stall_step=-1.0)
