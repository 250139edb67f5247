"""Kinematics of Baxter's right arm: FK facts, IK round trips, reachability, joint poses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planners import baxter as bx
from planners.baxter import (
    BASE_HEIGHT_IN_WORLD,
    OBJECT_SIZE,
    PATH_MAX_JOINT_STEP,
    Q_HOME_RIGHT,
    Q_REST_LEFT,
    RIGHT_ARM_JOINTS,
    TABLE,
    IKError,
    load_baxter,
)
from planners.layouts import load_layout
from planners.straight import plan_straight_line

PUBLISHED_ROW_Y = (-0.06, -0.26, -0.46, -0.66, -0.86)
PUBLISHED_ROW_X = 0.58
OBJECT_Z = -0.15
ROUND_TRIP_TOLERANCE = 5e-3  # m, the brief's bound; the solver reaches ~1e-5
PATH_SPACING = 0.008  # m: about one 30 Hz sample at the 0.25 m/s peak speed

FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module")
def robot() -> bx.Baxter:
    return load_baxter()


@pytest.fixture(scope="module")
def T_home(robot: bx.Baxter) -> np.ndarray:
    return robot.fk(Q_HOME_RIGHT)


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    cos = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(np.arccos(np.clip(cos, -1.0, 1.0)))


def quat_to_matrix(wxyz: np.ndarray) -> np.ndarray:
    """Independent of the module's conversion.  Shape: (..., 4) -> (..., 3, 3)."""
    w, x, y, z = np.moveaxis(wxyz, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


# --- model facts --------------------------------------------------------------------------------
def test_urdf_is_found_inside_the_installed_package() -> None:
    path = bx.find_baxter_urdf()
    assert path.is_file() and path.name == "baxter.urdf"
    assert "example-robot-data" in Path(path).as_posix()


def test_load_baxter_is_cached(robot: bx.Baxter) -> None:
    assert load_baxter() is robot


def test_joint_metadata(robot: bx.Baxter) -> None:
    names = robot.joint_names
    assert len(names) == 19 and len(set(names)) == 19
    assert tuple(names[i] for i in robot.arm_joint_indices) == RIGHT_ARM_JOINTS
    assert len(robot.joint_parents) == len(names)
    for i, parent in enumerate(robot.joint_parents):
        assert -1 <= parent < i  # parents come first: the viewer can nest nodes in order
    s0, s1 = robot.arm_joint_indices[:2]
    assert robot.joint_parents[s0] == -1 and robot.joint_parents[s1] == s0
    assert robot.lower.shape == robot.upper.shape == (7,)
    assert np.all(robot.lower < robot.upper)
    assert np.all((robot.lower <= Q_HOME_RIGHT) & (Q_HOME_RIGHT <= robot.upper))


def test_constants_are_read_only() -> None:
    with pytest.raises(ValueError):
        Q_HOME_RIGHT[0] = 0.0
    with pytest.raises(ValueError):
        Q_REST_LEFT[0] = 0.0


def test_scene_constants() -> None:
    assert BASE_HEIGHT_IN_WORLD == pytest.approx(0.924)
    assert TABLE.top_z + OBJECT_SIZE / 2 == pytest.approx(OBJECT_Z)
    assert 0.70 < BASE_HEIGHT_IN_WORLD + TABLE.top_z < 0.80  # a standard table height in world
    published = np.array([[PUBLISHED_ROW_X, y, OBJECT_Z] for y in PUBLISHED_ROW_Y])
    assert TABLE.contains_xy(published).all()
    assert TABLE.contains_xy(load_layout("uncluttered-row").positions).all()


# --- forward kinematics -------------------------------------------------------------------------
def test_fk_home_matches_the_published_start(T_home: np.ndarray) -> None:
    assert T_home.shape == (4, 4)
    np.testing.assert_allclose(T_home[3], [0, 0, 0, 1])
    np.testing.assert_allclose(T_home[:3, 3], [0.22, -0.65, 0.07], atol=0.01)
    # Gripper z axis points straight down (within 2 degrees).
    assert T_home[:3, 2] @ np.array([0.0, 0.0, -1.0]) > np.cos(np.radians(2.0))


def test_fk_batch_matches_fk(robot: bx.Baxter) -> None:
    rng = np.random.default_rng(0)
    q = rng.uniform(robot.lower, robot.upper, size=(6, 7))
    batch = robot.fk_batch(q)
    assert batch.shape == (6, 4, 4)
    for qi, Ti in zip(q, batch, strict=True):
        np.testing.assert_allclose(Ti, robot.fk(qi), atol=1e-12)


@pytest.mark.parametrize(
    "bad", [np.zeros(6), np.zeros((1, 7)), np.array([np.nan] + [0.0] * 6)], ids=str
)
def test_fk_rejects_bad_input(robot: bx.Baxter, bad: np.ndarray) -> None:
    with pytest.raises(ValueError, match="q_arm"):
        robot.fk(bad)


def test_fk_batch_rejects_bad_input(robot: bx.Baxter) -> None:
    with pytest.raises(ValueError, match=r"\(T, 7\)"):
        robot.fk_batch(np.zeros(7))


# --- inverse kinematics -------------------------------------------------------------------------
@FAST
@given(
    delta=st.lists(st.floats(-0.4, 0.4), min_size=7, max_size=7),
    seed_offset=st.floats(-0.2, 0.2),
)
def test_ik_round_trip_near_home(delta: list[float], seed_offset: float) -> None:
    robot = load_baxter()
    q_true = np.clip(Q_HOME_RIGHT + np.array(delta), robot.lower, robot.upper)
    T_target = robot.fk(q_true)
    q = robot.ik(T_target[:3, 3], T_target[:3, :3], Q_HOME_RIGHT + seed_offset)
    assert np.all((robot.lower <= q) & (q <= robot.upper))
    T = robot.fk(q)
    assert np.linalg.norm(T[:3, 3] - T_target[:3, 3]) < ROUND_TRIP_TOLERANCE
    assert rotation_angle(T[:3, :3], T_target[:3, :3]) < bx.IK_ACCEPT_ORIENTATION


@FAST
@given(x=st.floats(0.40, 0.60), y=st.floats(-0.80, 0.0), z=st.floats(OBJECT_Z, 0.10))
def test_ik_round_trip_over_the_table(x: float, y: float, z: float) -> None:
    robot = load_baxter()
    R_home = robot.fk(Q_HOME_RIGHT)[:3, :3]
    p = np.array([x, y, z])
    q = robot.ik(p, R_home, Q_HOME_RIGHT)
    assert np.all((robot.lower <= q) & (q <= robot.upper))
    T = robot.fk(q)
    assert np.linalg.norm(T[:3, 3] - p) < 1e-4  # far inside the 5 mm bound
    assert rotation_angle(T[:3, :3], R_home) < 1e-3


def test_ik_unreachable_target_raises_with_a_clear_message(
    robot: bx.Baxter, T_home: np.ndarray
) -> None:
    with pytest.raises(IKError, match=r"position error .* mm .*out of reach"):
        robot.ik(np.array([3.0, 0.0, 0.0]), T_home[:3, :3], Q_HOME_RIGHT)


def test_ik_rejects_bad_input(robot: bx.Baxter, T_home: np.ndarray) -> None:
    p, R = T_home[:3, 3], T_home[:3, :3]
    with pytest.raises(ValueError, match="p_base_gripper"):
        robot.ik(np.zeros(2), R, Q_HOME_RIGHT)
    with pytest.raises(ValueError, match="p_base_gripper must be finite"):
        robot.ik(np.array([np.nan, 0, 0]), R, Q_HOME_RIGHT)
    with pytest.raises(ValueError, match=r"R_base_gripper must have shape"):
        robot.ik(p, np.eye(4), Q_HOME_RIGHT)
    with pytest.raises(ValueError, match="rotation matrix"):
        robot.ik(p, 2 * np.eye(3), Q_HOME_RIGHT)
    with pytest.raises(ValueError, match="rotation matrix"):
        robot.ik(p, np.diag([1.0, 1.0, -1.0]), Q_HOME_RIGHT)  # a reflection
    with pytest.raises(ValueError, match="q_init"):
        robot.ik(p, R, np.zeros(6))


# --- the study row ------------------------------------------------------------------------------
def test_published_fifth_object_is_just_out_of_reach(robot: bx.Baxter, T_home: np.ndarray) -> None:
    # Why the layout file shifts the row (see planners/baxter.py).
    with pytest.raises(IKError):
        robot.ik(np.array([PUBLISHED_ROW_X, -0.86, OBJECT_Z]), T_home[:3, :3], Q_HOME_RIGHT)


def test_every_row_object_is_reachable_along_a_straight_line(
    robot: bx.Baxter, T_home: np.ndarray
) -> None:
    R_home, p_home = T_home[:3, :3], T_home[:3, 3]
    for target in load_layout("uncluttered-row").positions:
        q = robot.ik(target, R_home, Q_HOME_RIGHT)
        assert np.linalg.norm(robot.fk(q)[:3, 3] - target) < 1e-4
        n = int(np.ceil(np.linalg.norm(target - p_home) / PATH_SPACING)) + 1
        path = plan_straight_line(p_home, target, n)
        q_path = robot.ik_path(path, R_home, Q_HOME_RIGHT)
        assert q_path.shape == (n, 7)
        steps = np.abs(np.diff(np.vstack([Q_HOME_RIGHT, q_path]), axis=0))
        assert steps.max() < PATH_MAX_JOINT_STEP / 2
        reached = robot.fk_batch(q_path)[:, :3, 3]
        assert np.abs(reached - path).max() < 1e-3


def test_row_objects_keep_a_reach_margin(robot: bx.Baxter, T_home: np.ndarray) -> None:
    # The shift was chosen so that 3 cm around every object stays reachable.
    R_home = T_home[:3, :3]
    angles = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    ring = 0.03 * np.column_stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)])
    for target in load_layout("uncluttered-row").positions:
        for p in target + ring:
            robot.ik(p, R_home, Q_HOME_RIGHT)


def test_ik_path_rejects_a_jump(robot: bx.Baxter, T_home: np.ndarray) -> None:
    far = load_layout("uncluttered-row").positions[0]
    path = np.array([T_home[:3, 3], far])  # one sample apart: a visible jump
    with pytest.raises(IKError, match=r"path sample 1 of 2: joint right_\w+ jumps"):
        robot.ik_path(path, T_home[:3, :3], Q_HOME_RIGHT)


def test_ik_path_names_the_unreachable_sample(robot: bx.Baxter, T_home: np.ndarray) -> None:
    path = np.array([T_home[:3, 3], T_home[:3, 3], [3.0, 0.0, 0.0]])
    with pytest.raises(IKError, match="path sample 2 of 3"):
        robot.ik_path(path, T_home[:3, :3], Q_HOME_RIGHT)


def test_ik_path_rejects_bad_input(robot: bx.Baxter, T_home: np.ndarray) -> None:
    R = T_home[:3, :3]
    with pytest.raises(ValueError, match=r"\(T, 3\)"):
        robot.ik_path(np.zeros(3), R, Q_HOME_RIGHT)
    with pytest.raises(ValueError, match="at least one sample"):
        robot.ik_path(np.zeros((0, 3)), R, Q_HOME_RIGHT)
    with pytest.raises(ValueError, match="q_start"):
        robot.ik_path(T_home[None, :3, 3], R, np.zeros(8))


# --- joint poses for the viewer -----------------------------------------------------------------
def _compose(robot: bx.Baxter, wxyz: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """World poses of every joint from the local ones.  Shape: (J, 4), (J, 3) -> (J, 4, 4)."""
    local = np.tile(np.eye(4), (len(xyz), 1, 1))
    local[:, :3, :3] = quat_to_matrix(wxyz)
    local[:, :3, 3] = xyz
    world = np.empty_like(local)
    for j, parent in enumerate(robot.joint_parents):
        world[j] = local[j] if parent < 0 else world[parent] @ local[j]
    return world


def _gripper_in(robot: bx.Baxter, frame: str) -> tuple[int, np.ndarray]:
    model = robot.model
    f = model.frames[model.getFrameId(frame)]
    return robot.joint_names.index(model.names[f.parentJoint]), f.placement.homogeneous


def test_local_joint_poses_compose_to_fk(robot: bx.Baxter) -> None:
    rng = np.random.default_rng(1)
    q = np.vstack([Q_HOME_RIGHT, rng.uniform(robot.lower, robot.upper, size=(4, 7))])
    wxyz, xyz = robot.local_joint_poses(q)
    n_joints = len(robot.joint_names)
    assert wxyz.shape == (5, n_joints, 4) and xyz.shape == (5, n_joints, 3)
    np.testing.assert_allclose(np.linalg.norm(wxyz, axis=-1), 1.0, atol=1e-12)
    assert np.all(wxyz[..., 0] >= 0)  # w first, one sign convention
    joint, placement = _gripper_in(robot, "right_gripper")
    for t in range(len(q)):
        world = _compose(robot, wxyz[t], xyz[t])
        np.testing.assert_allclose(world[joint] @ placement, robot.fk(q[t]), atol=1e-9)


def test_left_arm_rests_at_the_mirror_of_home(robot: bx.Baxter) -> None:
    wxyz, xyz = robot.local_joint_poses(Q_HOME_RIGHT[None])
    world = _compose(robot, wxyz[0], xyz[0])
    left_joint, left_placement = _gripper_in(robot, "left_gripper")
    p_left = (world[left_joint] @ left_placement)[:3, 3]
    p_right = robot.fk(Q_HOME_RIGHT)[:3, 3]
    np.testing.assert_allclose(p_left, p_right * np.array([1.0, -1.0, 1.0]), atol=1e-6)


def test_local_joint_poses_rejects_a_single_configuration(robot: bx.Baxter) -> None:
    with pytest.raises(ValueError, match=r"\(T, 7\)"):
        robot.local_joint_poses(Q_HOME_RIGHT)


def test_fk_is_thread_safe(robot: bx.Baxter) -> None:
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(2)
    q = rng.uniform(robot.lower, robot.upper, size=(400, 7))
    expected = robot.fk_batch(q)
    with ThreadPoolExecutor(max_workers=4) as pool:
        got = np.array(list(pool.map(robot.fk, q)))
    np.testing.assert_array_equal(got, expected)


def test_ik_path_checks_the_step_from_q_start(robot: bx.Baxter, T_home: np.ndarray) -> None:
    q_start = Q_HOME_RIGHT + np.array([0.4, 0, 0, 0, 0, 0, 0])  # not where the path begins
    with pytest.raises(IKError, match="path sample 0 of 1: joint right_"):
        robot.ik_path(T_home[None, :3, 3], T_home[:3, :3], q_start)


def test_frame_positions_follow_the_arm(robot: bx.Baxter) -> None:
    """The gripper frame's origin is fk's; the shoulder (s0) stays put while the arm moves;
    the head's screen sits above the shoulders."""
    rng = np.random.default_rng(4)
    q = bx.Q_HOME_RIGHT + rng.uniform(-0.2, 0.2, size=(4, 7))
    frames = robot.frame_positions(q, bx.ARM_FRAMES)
    assert frames.shape == (4, len(bx.ARM_FRAMES), 3)
    np.testing.assert_allclose(frames[:, -1], robot.fk_batch(q)[:, :3, 3], atol=1e-12)
    np.testing.assert_allclose(frames[:, 0], frames[:1, 0].repeat(4, axis=0), atol=1e-12)
    head = robot.frame_positions(bx.Q_HOME_RIGHT[None, :], [bx.HEAD_FRAME])[0, 0]
    assert head[2] > frames[:, 0, 2].max() + 0.4
    with pytest.raises(ValueError, match="no frame"):
        robot.frame_positions(q, ["no_such_frame"])
