"""Straight lines, minimum-jerk timing, section cuts and the stored form of trajectories."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planners.baxter import PATH_MAX_JOINT_STEP, Q_HOME_RIGHT, load_baxter
from planners.layouts import load_layout
from planners.straight import plan_straight_line
from planners.trajectory import (
    DEFAULT_PEAK_SPEED,
    DEFAULT_RATE_HZ,
    MIN_JERK_PEAK_RATIO,
    SECTION_CUTS,
    SECTION_TIMINGS,
    SectionCut,
    Trajectory,
    build_trajectory,
    cut_arc_lengths,
    min_jerk,
    sample_path,
)

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
N_WAYPOINTS = 100  # the published rule ends sections 1 and 2 on waypoints 32 and 65

finite = st.floats(-2.0, 2.0, allow_nan=False)
points = st.lists(finite, min_size=3, max_size=3).map(np.array)


def random_polyline(seed: int, n: int) -> np.ndarray:
    """Segments 3-8 cm long in random directions: every section spans several samples."""
    rng = np.random.default_rng(seed)
    steps = rng.normal(size=(n - 1, 3))
    steps *= rng.uniform(0.03, 0.08, size=(n - 1, 1)) / np.linalg.norm(steps, axis=1, keepdims=True)
    return np.vstack([np.zeros(3), np.cumsum(steps, axis=0)])


@pytest.fixture(scope="module")
def robot():
    return load_baxter()


@pytest.fixture(scope="module")
def home(robot):
    T = robot.fk(Q_HOME_RIGHT)
    return T[:3, 3], T[:3, :3]


@pytest.fixture(scope="module")
def reaches(robot, home):
    """One straight-line trajectory from home to every object of the row."""
    p_home, R_home = home
    out = []
    for target in load_layout("uncluttered-row").positions:
        path = plan_straight_line(p_home, target, N_WAYPOINTS)
        out.append(
            (
                path,
                build_trajectory(path, baxter=robot, q_start=Q_HOME_RIGHT, R_base_gripper=R_home),
            )
        )
    return out


# --- plan_straight_line -------------------------------------------------------------------------
def test_straight_line_hand_built() -> None:
    path = plan_straight_line(np.array([0.0, 0.0, 0.0]), np.array([1.0, 2.0, -2.0]), 3)
    np.testing.assert_allclose(path, [[0, 0, 0], [0.5, 1, -1], [1, 2, -2]])
    two = plan_straight_line(np.ones(3), np.zeros(3), 2)
    np.testing.assert_array_equal(two, [np.ones(3), np.zeros(3)])


@given(start=points, target=points, n=st.integers(2, 50))
def test_straight_line_properties(start: np.ndarray, target: np.ndarray, n: int) -> None:
    path = plan_straight_line(start, target, n)
    assert path.shape == (n, 3)
    np.testing.assert_array_equal(path[0], start)
    np.testing.assert_array_equal(path[-1], target)
    steps = np.diff(path, axis=0)
    np.testing.assert_allclose(
        steps, np.broadcast_to((target - start) / (n - 1), steps.shape), atol=1e-12
    )


@pytest.mark.parametrize(
    ("start", "target", "n", "message"),
    [
        (np.zeros(2), np.zeros(3), 3, "start must have shape"),
        (np.zeros(3), np.zeros((1, 3)), 3, "target must have shape"),
        (np.array([np.nan, 0, 0]), np.zeros(3), 3, "start must be finite"),
        (np.zeros(3), np.array([0, np.inf, 0]), 3, "target must be finite"),
        (np.zeros(3), np.ones(3), 1, "at least 2"),
        (np.zeros(3), np.ones(3), 2.5, "integer"),
        (np.zeros(3), np.ones(3), True, "integer"),
    ],
)
def test_straight_line_rejects(start, target, n, message) -> None:
    with pytest.raises(ValueError, match=message):
        plan_straight_line(start, target, n)


# --- timing -------------------------------------------------------------------------------------
def test_min_jerk_profile() -> None:
    np.testing.assert_allclose(min_jerk(np.array([0.0, 0.5, 1.0])), [0.0, 0.5, 1.0])
    tau = np.linspace(0, 1, 100001)
    speed = np.gradient(min_jerk(tau), tau)
    assert speed.max() == pytest.approx(MIN_JERK_PEAK_RATIO, rel=1e-6)
    assert np.all(np.diff(min_jerk(tau)) >= 0)


def test_sample_path_hand_built() -> None:
    # 0.4 m at 0.25 m/s peak: D = 1.875 * 0.4 / 0.25 = 3.0 s exactly, 91 samples at 30 Hz.
    path = plan_straight_line(np.zeros(3), np.array([0.4, 0.0, 0.0]), 4)
    t, p, cuts = sample_path(path, section_cut="arc_length", section_timing="continuous")
    assert t[-1] == pytest.approx(3.0) and len(t) == 91
    np.testing.assert_allclose(t, np.arange(91) / 30.0, atol=1e-12)
    np.testing.assert_allclose(p[:, 0], 0.4 * min_jerk(t / 3.0), atol=1e-12)
    np.testing.assert_array_equal(p[:, 1:], 0.0)
    # Cuts at 1/3 and 2/3 of the arc; min-jerk is symmetric about t = 1.5 s.
    assert [c.index for c in cuts] == [len(t) - 1 - cuts[1].index, len(t) - 1 - cuts[0].index]
    assert cuts[0].time + cuts[1].time == pytest.approx(3.0)


def test_rest_to_rest_hand_built() -> None:
    # 0.4 m in thirds, each its own 1.0 s motion at 0.25 m/s peak: 31 samples each, sharing ends.
    path = plan_straight_line(np.zeros(3), np.array([0.4, 0.0, 0.0]), 4)
    t, p, cuts = sample_path(path, section_cut="arc_length", section_timing="rest_to_rest")
    assert len(t) == 91 and t[-1] == pytest.approx(3.0)
    assert [c.index for c in cuts] == [30, 60]
    np.testing.assert_allclose([c.time for c in cuts], [1.0, 2.0], atol=1e-12)
    np.testing.assert_allclose(p[[30, 60], 0], [0.4 / 3, 0.8 / 3], atol=1e-15)
    np.testing.assert_allclose(p[:31, 0], 0.4 / 3 * min_jerk(t[:31]), atol=1e-12)
    # Each section starts and ends at rest: the sample steps beside a cut are tiny.
    step = np.abs(np.diff(p[:, 0]))
    assert max(step[29], step[30], step[59], step[60]) < 0.01 * step.max()
    for c in cuts:
        assert c.time_fraction == pytest.approx(c.arc_fraction)  # equal peak speeds


def test_published_waypoint_rule() -> None:
    # The script slices N waypoints at floor(N/3), floor(2N/3): sections end on the slices' last.
    for n, ends in ((15, [4, 9]), (6, [1, 3]), (10, [2, 5]), (100, [32, 65]), (31, [9, 19])):
        s_way = np.arange(n, dtype=float)
        np.testing.assert_array_equal(cut_arc_lengths(s_way, n_sections=3), ends)
    np.testing.assert_array_equal(
        cut_arc_lengths(np.arange(10.0), n_sections=2, section_cut="waypoints"), [4]
    )
    s_way = np.array([0.0, 1.0, 3.0, 6.0])
    np.testing.assert_allclose(
        cut_arc_lengths(s_way, n_sections=3, section_cut="arc_length"), [2, 4]
    )
    np.testing.assert_allclose(
        cut_arc_lengths(s_way, n_sections=3, section_cut="time"), 6 * min_jerk(np.array([1, 2]) / 3)
    )
    with pytest.raises(ValueError, match="section_cut must be one of"):
        cut_arc_lengths(s_way, n_sections=3, section_cut="thirds")


def test_waypoint_cuts_lie_on_the_waypoints() -> None:
    path = random_polyline(7, 15)
    t, p, cuts = sample_path(path, section_cut="waypoints", section_timing="rest_to_rest")
    np.testing.assert_allclose(p[[c.index for c in cuts]], path[[4, 9]], atol=1e-9)
    t2, p2, cuts2 = sample_path(path, section_cut="waypoints", section_timing="continuous")
    for c in cuts2:  # continuous: the sample nearest the waypoint's arc length
        assert min(np.linalg.norm(p2[c.index] - path[[4, 9]], axis=1)) <= DEFAULT_PEAK_SPEED / 30
    assert t2[-1] == pytest.approx(t[-1])  # the same total duration either way


def test_time_cuts_fall_at_equal_times_of_a_continuous_motion() -> None:
    path = random_polyline(3, 20)
    t, _, cuts = sample_path(path, section_cut="time", section_timing="continuous")
    half_step = 0.5 / DEFAULT_RATE_HZ / t[-1]
    np.testing.assert_allclose([c.time_fraction for c in cuts], [1 / 3, 2 / 3], atol=half_step)


def test_last_sample_is_exactly_at_the_end() -> None:
    path = plan_straight_line(np.zeros(3), np.array([0.3, 0.1, 0.0]), 10)
    t, p, _ = sample_path(path, rate_hz=30.0, section_timing="continuous")
    length = np.linalg.norm([0.3, 0.1, 0.0])
    assert t[-1] == pytest.approx(MIN_JERK_PEAK_RATIO * length / DEFAULT_PEAK_SPEED, rel=1e-12)
    np.testing.assert_allclose(np.diff(t)[:-1], 1 / 30.0, atol=1e-12)
    assert 0 < np.diff(t)[-1] <= 1 / 30.0 + 1e-12
    np.testing.assert_array_equal(p[-1], path[-1])
    np.testing.assert_array_equal(p[0], path[0])


def test_rest_to_rest_sections_play_at_the_sample_rate() -> None:
    # The viewer indexes a section's samples at rate_hz from its start: steps are 1/rate_hz
    # except each section's last, which ends exactly at the section's end.
    path = random_polyline(11, 12)
    t, _, cuts = sample_path(path, rate_hz=30.0, section_timing="rest_to_rest")
    bounds = [0, *(c.index for c in cuts), len(t) - 1]
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        steps = np.diff(t[a : b + 1])
        np.testing.assert_allclose(steps[:-1], 1 / 30.0, atol=1e-9)
        assert 0 < steps[-1] <= 1 / 30.0 + 1e-9


@FAST
@given(
    offset=points,
    n=st.integers(6, 60),
    seed=st.integers(0, 2**31 - 1),
    cut=st.sampled_from(SECTION_CUTS),
    timing=st.sampled_from(SECTION_TIMINGS),
)
def test_cut_fractions_are_translation_invariant(offset, n, seed, cut, timing) -> None:
    path = random_polyline(seed, n)
    t, _, cuts = sample_path(path, section_cut=cut, section_timing=timing)
    t2, _, cuts2 = sample_path(path + offset, section_cut=cut, section_timing=timing)
    np.testing.assert_allclose(t2, t, rtol=1e-9)
    assert [c.index for c in cuts2] == [c.index for c in cuts]
    for a, b in zip(cuts, cuts2, strict=True):
        assert b.time_fraction == pytest.approx(a.time_fraction, abs=1e-9)
        assert b.arc_fraction == pytest.approx(a.arc_fraction, abs=1e-9)


@FAST
@given(
    n=st.integers(6, 60),
    seed=st.integers(0, 2**31 - 1),
    rate=st.sampled_from([10, 30, 60]),
    cut=st.sampled_from(SECTION_CUTS),
    timing=st.sampled_from(SECTION_TIMINGS),
)
def test_sampled_path_respects_peak_speed_and_cuts(n, seed, rate, cut, timing) -> None:
    path = random_polyline(seed, n)
    t, p, cuts = sample_path(path, rate_hz=rate, section_cut=cut, section_timing=timing)
    assert np.all(np.diff(t) > 0) and t[0] == 0.0
    speed = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)
    # Chords between samples are shorter than the curve, whose length is itself measured
    # on a fine polyline: the peak speed holds to a fraction of a percent.
    assert speed.max() <= DEFAULT_PEAK_SPEED * 1.005
    fractions = [c.time_fraction for c in cuts]
    assert fractions == sorted(fractions) and 0 < fractions[0] and fractions[-1] < 1
    for k, c in enumerate(cuts, start=1):
        assert c.time == t[c.index] and c.time_fraction == pytest.approx(t[c.index] / t[-1])
        if cut == "waypoints":
            waypoint = path[(k * n) // 3 - 1]
            # Exactly on it from rest to rest; within a sample step when continuous.
            tolerance = 1e-6 if timing == "rest_to_rest" else 1.01 * DEFAULT_PEAK_SPEED / rate
            assert np.linalg.norm(p[c.index] - waypoint) <= tolerance


def test_the_curve_through_keyframes_has_no_corners() -> None:
    # A right-angle polyline: the played path turns smoothly through the corner waypoint.
    path = np.array([[0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.2, 0.1, 0], [0.2, 0.2, 0]], float)
    _, p, _ = sample_path(path, rate_hz=120.0, n_sections=1)
    step = np.diff(p, axis=0)
    unit = step / np.linalg.norm(step, axis=1, keepdims=True)
    turn = np.degrees(np.arccos(np.clip(np.sum(unit[1:] * unit[:-1], axis=1), -1, 1)))
    assert turn.max() < 20.0  # a polyline would turn 90 degrees in one step
    assert min(np.linalg.norm(p - path[2], axis=1)) < 0.25 / 120.0  # passes within a step


@FAST
@given(st.integers(3, 12), st.integers(0, 10_000))
def test_a_coordinate_that_only_falls_keeps_falling(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    path = np.column_stack(
        [
            np.cumsum(rng.uniform(0.01, 0.1, n)),
            rng.uniform(-0.1, 0.1, n),
            -np.cumsum(rng.uniform(0.0, 0.05, n)),
        ]
    )
    _, p, _ = sample_path(path, n_sections=1)
    assert np.all(np.diff(p[:, 2]) <= 1e-12)


def test_duplicate_waypoints_are_harmless() -> None:
    x = [0.0, 0.05, 0.1, 0.1, 0.15, 0.2, 0.25]
    path = np.column_stack([x, np.zeros(7), np.zeros(7)])
    for timing in SECTION_TIMINGS:
        t, p, cuts = sample_path(path, section_timing=timing)
        assert np.all(np.isfinite(p)) and np.all(np.diff(p[:, 0]) >= 0)
        # Sections end on waypoints 1 and 3 (floor(7/3) - 1, floor(14/3) - 1).
        np.testing.assert_allclose([c.arc_fraction for c in cuts], [0.2, 0.4], atol=0.05)


def test_a_section_without_motion_is_rejected() -> None:
    # Waypoints 0 and 1 coincide, so the first section (ending on waypoint 1) has no length.
    path = np.array([[0, 0, 0], [0, 0, 0], [0.1, 0, 0], [0.2, 0, 0], [0.3, 0, 0], [0.4, 0, 0]])
    with pytest.raises(ValueError, match="leave an empty section"):
        sample_path(path.astype(float))


def test_too_few_samples_for_the_sections_is_rejected() -> None:
    path = plan_straight_line(np.zeros(3), np.array([0.1, 0.0, -0.05]), 10)
    with pytest.raises(ValueError, match="too few samples for 3 sections"):
        sample_path(path, rate_hz=1.0, section_timing="continuous")


def test_one_section_has_no_cuts() -> None:
    t, _, cuts = sample_path(plan_straight_line(np.zeros(3), np.ones(3) * 0.1, 5), n_sections=1)
    assert cuts == ()


# --- build_trajectory on the study reaches ------------------------------------------------------
def test_reaches_have_three_contiguous_sections(reaches) -> None:
    for _, traj in reaches:
        assert traj.n_sections == 3 and len(traj.cuts) == 2
        slices = [traj.section_slice(k) for k in (1, 2, 3)]
        assert slices[0][0] == 0 and slices[-1][1] == traj.n_samples - 1
        for (_, stop), (start, _) in zip(slices, slices[1:], strict=False):
            assert stop == start  # the pause sample ends one section and starts the next
        covered = set().union(*(range(a, b + 1) for a, b in slices))
        assert covered == set(range(traj.n_samples))
        assert all(a < b for a, b in slices)


def test_straight_line_cuts_follow_the_published_rule(reaches) -> None:
    for _, traj in reaches:
        # Sections 1 and 2 end on waypoints 32 and 65 of 100 evenly spaced ones; from rest to
        # rest, time and path fractions agree.
        fractions = [c.arc_fraction for c in traj.cuts]
        np.testing.assert_allclose(fractions, [32 / 99, 65 / 99], atol=1e-6)
        for c in traj.cuts:
            assert c.time == traj.t[c.index]
            assert c.time_fraction == pytest.approx(c.time / traj.duration)
            assert c.time_fraction == pytest.approx(c.arc_fraction, abs=1e-6)
        np.testing.assert_allclose(
            traj.section_durations(), np.diff([0, *(c.time for c in traj.cuts), traj.duration])
        )
        assert traj.boundary_fractions()[0] == (0.0, 0.0)
        assert traj.boundary_fractions()[-1] == (1.0, 1.0)


def test_reaches_timing_speed_and_joints(robot, reaches) -> None:
    for path, traj in reaches:
        assert traj.t[0] == 0.0 and np.all(np.diff(traj.t) > 0)
        length = np.linalg.norm(path[-1] - path[0])
        assert traj.duration == pytest.approx(MIN_JERK_PEAK_RATIO * length / DEFAULT_PEAK_SPEED)
        speed = np.linalg.norm(np.diff(traj.p_base_gripper, axis=0), axis=1) / np.diff(traj.t)
        assert speed.max() <= DEFAULT_PEAK_SPEED * (1 + 1e-9)
        assert speed.max() >= 0.99 * DEFAULT_PEAK_SPEED
        steps = np.abs(np.diff(np.vstack([Q_HOME_RIGHT, traj.q]), axis=0))
        assert steps.max() < PATH_MAX_JOINT_STEP / 2
        assert np.all((robot.lower <= traj.q) & (traj.q <= robot.upper))
        reached = robot.fk_batch(traj.q)[:, :3, 3]
        assert np.abs(reached - traj.p_base_gripper).max() < 1e-3
        np.testing.assert_allclose(traj.p_base_gripper[-1], path[-1], atol=0)


def test_arrays_are_read_only(reaches) -> None:
    traj = reaches[0][1]
    for arr in (traj.t, traj.p_base_gripper, traj.q):
        with pytest.raises(ValueError):
            arr[0] = 0.0
    with pytest.raises(AttributeError):
        traj.t = np.zeros(3)  # type: ignore[misc]


def test_round_trip_through_json(reaches) -> None:
    for _, traj in reaches:
        back = Trajectory.from_dict(json.loads(json.dumps(traj.to_dict())))
        np.testing.assert_array_equal(back.t, traj.t)
        np.testing.assert_array_equal(back.p_base_gripper, traj.p_base_gripper)
        np.testing.assert_array_equal(back.q, traj.q)
        assert back.cuts == traj.cuts


# --- build_trajectory validation ----------------------------------------------------------------
def _good(robot, home):
    p_home, R_home = home
    path = plan_straight_line(p_home, p_home + np.array([0.1, 0.0, -0.05]), 10)
    return path, {"baxter": robot, "q_start": Q_HOME_RIGHT, "R_base_gripper": R_home}


BAD_BUILDS = [
    ("path", np.zeros((5, 2)), r"path must have shape \(N, 3\)"),
    ("path", np.zeros(3), r"path must have shape \(N, 3\)"),
    ("path", np.zeros((1, 3)), "at least 2 waypoints"),
    ("path", np.full((4, 3), np.nan), "path must be finite"),
    ("path", np.zeros((6, 3)), "zero length"),
    ("path", np.zeros((3, 3)) + np.arange(3)[:, None] * 0.1, "3 sections need at least 4"),
    ("baxter", object(), "baxter must be a Baxter"),
    ("q_start", np.zeros(6), r"q_start must have shape \(7,\)"),
    ("q_start", np.full(7, np.nan), "q_start must be finite"),
    ("R_base_gripper", np.eye(4), r"R_base_gripper must have shape \(3, 3\)"),
    ("R_base_gripper", np.full((3, 3), np.inf), "R_base_gripper must be finite"),
    ("R_base_gripper", 2 * np.eye(3), "rotation matrix"),
    ("R_base_gripper", -np.eye(3), "rotation matrix"),
    ("n_sections", 0, "at least 1"),
    ("n_sections", 3.0, "n_sections must be an integer"),
    ("n_sections", True, "n_sections must be an integer"),
    ("rate_hz", 0, "rate_hz must be finite and > 0"),
    ("rate_hz", -30, "rate_hz must be finite and > 0"),
    ("rate_hz", float("nan"), "rate_hz must be finite and > 0"),
    ("rate_hz", "30", "rate_hz must be a number"),
    ("peak_speed", 0.0, "peak_speed must be finite and > 0"),
    ("peak_speed", float("inf"), "peak_speed must be finite and > 0"),
    ("section_cut", "thirds", "section_cut must be one of waypoints, time, arc_length"),
    ("section_timing", "smooth", "section_timing must be one of rest_to_rest, continuous"),
    ("path", np.arange(15.0).reshape(5, 3), 'section_cut "waypoints" needs at least 6'),
]


@pytest.mark.parametrize(("field", "value", "message"), BAD_BUILDS)
def test_build_trajectory_rejects(robot, home, field, value, message) -> None:
    path, kwargs = _good(robot, home)
    if field == "path":
        path = value
    else:
        kwargs[field] = value
    with pytest.raises(ValueError, match=message):
        build_trajectory(path, **kwargs)


def test_build_trajectory_good_case_builds(robot, home) -> None:
    path, kwargs = _good(robot, home)
    traj = build_trajectory(path, **kwargs)
    assert traj.q.shape == (traj.n_samples, 7)


# --- Trajectory and SectionCut validation -------------------------------------------------------
def _doc(reaches) -> dict:
    return reaches[1][1].to_dict()


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.pop("q"), "lacks keys"),
        (lambda d: d.update(format="trajectory/0"), "unknown trajectory format"),
        (lambda d: d.update(frame="world"), "base frame"),
        (lambda d: d.update(joints=d["joints"][::-1]), "joints"),
        (lambda d: d.update(cuts={}), "cuts must be a list"),
        (lambda d: d["cuts"][0].pop("time"), r"cuts\[0\] must be a dict"),
        (lambda d: d["cuts"][0].update(time="1"), "cut time must be a number"),
        (lambda d: d["cuts"][0].update(arc_fraction=1.5), r"arc_fraction must lie in \[0, 1\]"),
        (lambda d: d["cuts"][0].update(index=2.0), "cut index must be an integer"),
        (lambda d: d["cuts"][0].update(time=d["cuts"][0]["time"] + 0.01), "its sample is at"),
        (lambda d: d["cuts"].reverse(), "strictly increasing"),
        (lambda d: d["cuts"][1].update(index=len(d["t"]) - 1, time=d["t"][-1]), "inside 1.."),
        (lambda d: d.update(t=d["t"][:-1]), "one row per sample"),
        (lambda d: d.update(q=[row[:6] for row in d["q"]]), r"q must have shape \(T, 7\)"),
        (lambda d: d["p_base_gripper"][3].__setitem__(0, float("nan")), "must be finite"),
        (lambda d: d.update(t=[x + 1.0 for x in d["t"]]), "must start at 0"),
        (lambda d: d["t"].__setitem__(5, d["t"][4]), "strictly increasing"),
        (
            lambda d: d.update(t=[0.0], p_base_gripper=[[0, 0, 0]], q=[[0] * 7], cuts=[]),
            "at least 2 samples",
        ),
    ],
)
def test_from_dict_rejects(reaches, mutate, message) -> None:
    doc = _doc(reaches)
    mutate(doc)
    with pytest.raises(ValueError, match=message):
        Trajectory.from_dict(doc)


def test_from_dict_rejects_a_non_dict() -> None:
    with pytest.raises(ValueError, match="must be a dict"):
        Trajectory.from_dict([])  # type: ignore[arg-type]


def test_section_slice_rejects(reaches) -> None:
    traj = reaches[0][1]
    for k in (0, 4, 1.0, True):
        with pytest.raises(ValueError, match="section number"):
            traj.section_slice(k)  # type: ignore[arg-type]


def test_section_cut_is_a_plain_value() -> None:
    cut = SectionCut(index=3, time=0.1, time_fraction=0.25, arc_fraction=0.2)
    assert cut == SectionCut(index=3, time=0.1, time_fraction=0.25, arc_fraction=0.2)
    with pytest.raises(ValueError, match="time must be finite"):
        SectionCut(index=3, time=-0.1, time_fraction=0.25, arc_fraction=0.2)
