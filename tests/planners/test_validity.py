"""Motion validity: hand-built paths that pass, clip an object, end off the target."""

from __future__ import annotations

import io

import numpy as np
import pytest

from planners import (
    GRIPPER_CLEARANCE_RADIUS,
    MotionRequest,
    check_motion,
    check_motions,
    format_failures,
    load_layout,
    study_motions,
)
from planners.baxter import OBJECT_SIZE
from planners.layouts import Layout, SceneObject
from planners.validity import densify, object_distance

Z = -0.15


def scene() -> Layout:
    objects = (
        SceneObject(1, "A", "cube", "#000000", [0.5, 0.0, Z], name="cube"),
        SceneObject(2, "B", "cylinder", "#111111", [0.5, -0.2, Z], name="can"),
        SceneObject(3, "T", "cube", "#222222", [0.8, 0.0, Z], name="target"),
    )
    return Layout("test", "", objects)


def test_a_path_over_the_objects_passes() -> None:
    start, target = np.array([0.3, 0.0, 0.1]), np.array([0.8, 0.0, Z])
    path = np.array([start, [0.75, 0.0, 0.1], target])  # over A, then straight down
    check = check_motion(path, scene(), 3, converged=True)
    assert check.ok and check.failures == ()
    assert check.closest_object == "A"
    # closest: right above A, 0.1 - (Z + size / 2) above its top, less the gripper radius
    expected = 0.1 - (Z + OBJECT_SIZE / 2) - GRIPPER_CLEARANCE_RADIUS
    assert check.min_clearance == pytest.approx(expected, abs=1e-9)
    assert check.end_error == 0.0 and check.converged is True


def test_a_path_through_an_object_fails_naming_it() -> None:
    start, target = np.array([0.3, 0.0, Z]), np.array([0.8, 0.0, Z])
    check = check_motion(np.array([start, target]), scene(), 3)
    assert not check.ok
    assert check.closest_object == "A"
    assert check.min_clearance == pytest.approx(-OBJECT_SIZE / 2 - GRIPPER_CLEARANCE_RADIUS)
    np.testing.assert_allclose(check.closest_point, [0.5, 0.0, Z], atol=1e-3)
    (reason,) = check.failures
    assert "enters object A (cube)" in reason and "4.5 cm" in reason


def test_grazing_a_cylinder_within_the_radius_fails() -> None:
    # passes 3 cm from the can's axis: 0.5 cm from its side, inside the 2 cm sphere
    y = -0.2 + OBJECT_SIZE / 2 + 0.005
    path = np.array([[0.3, y, Z], [0.8, y, Z], [0.8, 0.0, Z]])
    check = check_motion(path, scene(), 3)
    assert check.closest_object == "B"
    assert check.min_clearance == pytest.approx(0.005 - GRIPPER_CLEARANCE_RADIUS, abs=1e-9)
    assert not check.ok
    # the same path past the corner of a cube would be farther away: cylinders are exact
    assert object_distance([[0.5 + 0.02, -0.2 + 0.02, Z]], scene().by_id(2))[0] == pytest.approx(
        np.hypot(0.02, 0.02) - OBJECT_SIZE / 2
    )


def test_a_path_ending_off_the_target_fails() -> None:
    path = np.array([[0.3, 0.0, 0.1], [0.75, 0.0, 0.1], [0.8, 0.0, Z + 0.05]])
    check = check_motion(path, scene(), 3)
    assert check.end_error == pytest.approx(0.05)
    (reason,) = check.failures
    assert "ends 5.0 cm from target T" in reason


def test_an_unconverged_field_fails() -> None:
    path = np.array([[0.3, 0.0, 0.1], [0.75, 0.0, 0.1], [0.8, 0.0, Z]])
    (reason,) = check_motion(path, scene(), 3, converged=False).failures
    assert "did not converge" in reason
    assert check_motion(path, scene(), 3, converged=None).ok


def test_signed_distance_inside_and_outside() -> None:
    cube = scene().by_id(1)
    half = OBJECT_SIZE / 2
    d = object_distance([[0.5, 0.0, Z], [0.5 + half + 0.01, 0.0, Z], [0.6, 0.1, Z]], cube)
    np.testing.assert_allclose(d, [-half, 0.01, np.hypot(0.1 - half, 0.1 - half)])


def test_densify_keeps_points_and_bounds_the_step() -> None:
    path = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.1, 0.0, 0.0]])
    dense = densify(path, 0.003)
    assert np.array_equal(dense[0], path[0]) and np.array_equal(dense[-1], path[-1])
    assert np.linalg.norm(np.diff(dense, axis=0), axis=1).max() <= 0.003 + 1e-12
    with pytest.raises(ValueError, match="shape"):
        densify(np.zeros((3, 2)))


def test_failures_name_the_motion(tmp_path, capsys) -> None:
    row = load_layout("uncluttered-row")
    request = MotionRequest(row, 2, "straight_line")
    (motion,) = study_motions([request], cache_dir=tmp_path, progress=None, on_invalid="error")
    ((title, check),) = check_motions([motion])
    assert title == "uncluttered-row target B (id 2) straight_line" and check.ok
    assert format_failures([(title, check)]) == ""
    bad = check_motion(np.array([[0.3, 0.0, Z], [0.8, 0.0, Z]]), scene(), 3)
    text = format_failures([("test target T (id 3) straight_line", bad)])
    assert text.startswith("test target T (id 3) straight_line: the gripper")
    with pytest.raises(ValueError, match="on_invalid must be one of"):
        study_motions([request], cache_dir=tmp_path, progress=io.StringIO(), on_invalid="x")


def test_a_section_shorter_than_the_minimum_fails_naming_it() -> None:
    path = np.array([[0.3, 0.0, 0.1], [0.75, 0.0, 0.1], [0.8, 0.0, Z]])
    check = check_motion(
        path, scene(), 3, section_durations=[1.2, 0.6, 0.9], min_section_duration=1
    )
    (reason,) = check.failures
    assert reason == "section 2 lasts 0.60 s, section 3 lasts 0.90 s (minimum 1.00 s)"
    assert check_motion(path, scene(), 3, section_durations=[1.2, 1.0], min_section_duration=1).ok
    assert check_motion(path, scene(), 3, min_section_duration=5.0).ok  # no durations given


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"section_durations": [1.0, np.nan]}, "section_durations must be finite and >= 0"),
        ({"section_durations": [-1.0]}, "section_durations must be finite and >= 0"),
        ({"min_section_duration": -0.5}, "min_section_duration must be finite and >= 0"),
        ({"min_section_duration": float("inf")}, "min_section_duration must be finite and >= 0"),
        ({"min_section_duration": "1"}, "min_section_duration must be a number"),
    ],
)
def test_bad_section_durations_are_rejected(kwargs, message) -> None:
    path = np.array([[0.3, 0.0, 0.1], [0.8, 0.0, Z]])
    with pytest.raises(ValueError, match=message):
        check_motion(path, scene(), 3, **kwargs)


def test_study_motions_enforce_the_minimum_section_duration(tmp_path) -> None:
    row = load_layout("uncluttered-row")
    request = MotionRequest(row, 2, "straight_line")
    (motion,) = study_motions([request], cache_dir=tmp_path, progress=None)
    shortest = float(motion.trajectory.section_durations().min())
    study_motions([request], cache_dir=tmp_path, progress=None, on_invalid="error",
                  min_section_duration=shortest)  # fmt: skip
    with pytest.raises(ValueError, match=r"target B \(id 2\) straight_line: section \d lasts"):
        study_motions([request], cache_dir=tmp_path, progress=None, on_invalid="error",
                      min_section_duration=shortest + 0.01)  # fmt: skip
