"""Baxter kinematics for the study: forward and inverse kinematics of the right gripper.

The full Baxter model of ``example-robot-data`` (installed with the package, no network) is
loaded with pinocchio.  Only the seven right-arm joints move; the left arm stays at
``Q_REST_LEFT`` (the mirror image of the home pose), the head and the fingers at 0.

Frames
------
"base"  Baxter base frame (metres, x forward, y left, z up): the frame of every layout file and of
        every array named ``*_base_*`` here.
"world" Viewer frame, floor at z = 0.  ``T_world_base`` is the pure translation
        (0, 0, BASE_HEIGHT_IN_WORLD): the pedestal bottom lies at z = -0.924 in the base frame.

Inverse kinematics
------------------
Damped least squares on the full 6-D pose error ``e = log6(T_base_gripper^-1 T_target)``, with
the frame Jacobian J in the LOCAL (gripper) frame restricted to the seven right-arm columns::

    dq = J^T (J J^T + lambda^2 I)^-1 e  +  n n^T k (q_home - q) / |n|^2

Plain DLS drifts into odd elbow-up postures; the second term pulls toward ``Q_HOME_RIGHT`` inside
the one-dimensional null space of the pose task, spanned by n, the signed 6x6 minors of J (exact:
a damped projector would leak the pull into the task).  A joint at a limit that the step pushes
further is locked and the step re-planned without it; the step is scaled to at most
``IK_MAX_STEP`` rad on any joint, and q is clipped to the limits after every iteration.  When the
direct solve misses a far target, ``ik`` walks there in ``IK_WALK_STEP`` Cartesian steps before
giving up.  Targets are gripper-frame poses: with the gripper down, the fingertips are 2 cm above
the frame, so a cube centre as target puts the fingers around the cube.

Reachability of the published row (verified by ``tests/planners/test_baxter.py``)
---------------------------------------------------------------------------------
The study fixes the gripper orientation; here it is ``R_home``, the rotation of
``fk(Q_HOME_RIGHT)`` (pointing down within 1.5 degrees).  With it, the right arm's reach on the
object plane z = -0.15 ends at y = -0.854 for x = 0.58 (y = -0.914 at x = 0.50, -0.774 at 0.66):
the published fifth object (0.58, -0.86, -0.15) is 6 mm out of reach, and at x = 0.57 it is
reached only with the elbow almost straight (near-singular, joint steps of 0.09 rad per 2 mm).

Layout shift: the row is moved 0.06 m toward the robot, to x = 0.52 (y and z as published).
That is the smallest shift in 1 cm steps for which every object has 3 cm of reachable table all
around it (so paths that end or overshoot near a target stay reachable); the alternative +0.05 m
in y would move the row relative to the start instead.  With it, ``ik`` reaches all five objects
from ``Q_HOME_RIGHT`` and ``ik_path`` follows the straight line from the home gripper position
(0.224, -0.647, 0.073) to each object without joint jumps (largest step 0.017 rad per 2 mm).
"""

from __future__ import annotations

import functools
import importlib.metadata
import math
import sys
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

# --- Model -------------------------------------------------------------------------------------
URDF_DISTRIBUTION = "example-robot-data"
URDF_SUFFIX = "robots/baxter_description/urdf/baxter.urdf"
# Fallback when the distribution's file list is unavailable: cmeel installs next to site-packages.
URDF_CMEEL_RELATIVE = Path("cmeel.prefix/share/example-robot-data") / URDF_SUFFIX

RIGHT_ARM_JOINTS: tuple[str, ...] = (
    "right_s0",
    "right_s1",
    "right_e0",
    "right_e1",
    "right_w0",
    "right_w1",
    "right_w2",
)
LEFT_ARM_JOINTS: tuple[str, ...] = tuple(n.replace("right_", "left_") for n in RIGHT_ARM_JOINTS)
GRIPPER_FRAME = "right_gripper"
# The right arm from shoulder to gripper, as a viewer must show it: the frame of every arm joint
# (right_upper_shoulder is s0, on the shoulder; right_lower_elbow e1, the elbow) and the gripper.
ARM_FRAMES: tuple[str, ...] = (
    "right_upper_shoulder",
    "right_lower_shoulder",
    "right_upper_elbow",
    "right_lower_elbow",
    "right_upper_forearm",
    "right_lower_forearm",
    "right_wrist",
    GRIPPER_FRAME,
)
# The head's screen (Baxter's face): its frame, and a box about that frame's origin, in the base
# frame's axes, about as large as the screen's mesh (which spans 10 x 27 x 18 cm; metres).
HEAD_FRAME = "screen"
HEAD_HALF_EXTENT: tuple[float, float, float] = (0.05, 0.134, 0.09)

# Published home configuration of the study code (s0, s1, e0, e1, w0, w1, w2).
Q_HOME_RIGHT: np.ndarray = np.array([-1.3009, -1.1064, 1.1765, 2.1888, -0.5662, 0.8754, -2.5081])
# Mirroring an arm in the x-z plane flips the sign of the twist joints (s0, e0, w0, w2).
_MIRROR_SIGNS = np.array([-1.0, 1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
Q_REST_LEFT: np.ndarray = Q_HOME_RIGHT * _MIRROR_SIGNS
Q_HOME_RIGHT.setflags(write=False)
Q_REST_LEFT.setflags(write=False)

# --- Scene -------------------------------------------------------------------------------------
BASE_HEIGHT_IN_WORLD: float = 0.924
OBJECT_SIZE: float = 0.05

# --- IK tuning ---------------------------------------------------------------------------------
IK_DAMPING = 0.01  # lambda: keeps steps bounded near singularities
IK_POSTURE_GAIN = 0.05  # null-space pull toward Q_HOME_RIGHT, per iteration
IK_SINGULAR_MINORS = 1e-12  # squared norm of the null-space vector below which J is singular
IK_MAX_STEP = 0.2  # rad, largest change of any joint in one iteration
IK_MAX_ITERATIONS = 300
IK_STOP_POSITION = 1e-5  # m: iterate until this tight error ...
IK_STOP_ORIENTATION = 1e-4  # rad
IK_ACCEPT_POSITION = 1e-3  # m: ... and fail if, after the last iteration, worse than this
IK_ACCEPT_ORIENTATION = 1e-2  # rad
IK_WALK_STEP = 0.01  # m: step of the fallback walk to a target the direct solve missed
IK_WALK_ANGLE = 0.1  # rad: its rotation step
PATH_MAX_JOINT_STEP = 0.15  # rad: largest joint change allowed between consecutive path samples
ROTATION_TOLERANCE = 1e-6  # orthonormality check of R_base_gripper inputs

# Column selections and signs giving the null-space vector of a 6x7 Jacobian from its minors.
_MINOR_COLUMNS = np.array([[c for c in range(7) if c != i] for i in range(7)])
_MINOR_SIGNS = np.array([(-1.0) ** i for i in range(7)])
_DAMPING_6 = IK_DAMPING**2 * np.eye(6)


@dataclass(frozen=True)
class Table:
    """Axis-aligned table top in the base frame (metres), in front of and right of the robot.

    It lies under the published row (x = 0.58, y = -0.06 ... -0.86) and the shifted one (x = 0.52)
    with margin; ``top_z`` puts
    ``OBJECT_SIZE`` cubes centred at z = -0.15 on it (world height 0.749 m, a standard table).
    """

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    top_z: float

    def contains_xy(self, xy: np.ndarray) -> np.ndarray:
        """Whether points lie over the table.  Shape: (..., 2 or 3) -> (...)."""
        xy = np.asarray(xy, dtype=float)
        return (
            (xy[..., 0] >= self.x_min)
            & (xy[..., 0] <= self.x_max)
            & (xy[..., 1] >= self.y_min)
            & (xy[..., 1] <= self.y_max)
        )


TABLE = Table(x_min=0.35, x_max=0.95, y_min=-1.15, y_max=0.35, top_z=-0.175)


class IKError(RuntimeError):
    """Inverse kinematics failed: target out of reach, or a path would need a joint jump."""


def find_baxter_urdf() -> Path:
    """Locate ``baxter.urdf`` inside the installed example-robot-data package (no network)."""
    try:
        dist = importlib.metadata.distribution(URDF_DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        dist = None
    if dist is not None and dist.files:
        for file in dist.files:
            if str(file).replace("\\", "/").endswith(URDF_SUFFIX):
                path = Path(str(dist.locate_file(file)))
                if path.is_file():
                    return path
    for entry in sys.path:
        candidate = Path(entry) / URDF_CMEEL_RELATIVE
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(
        f"baxter.urdf not found: install the '{URDF_DISTRIBUTION}' package (it ships {URDF_SUFFIX})"
    )


def _check_rotation(R: np.ndarray, name: str) -> np.ndarray:
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f"{name} must have shape (3, 3), got {R.shape}")
    if not np.all(np.isfinite(R)):
        raise ValueError(f"{name} must be finite")
    if np.abs(R.T @ R - np.eye(3)).max() > ROTATION_TOLERANCE or np.linalg.det(R) < 0:
        raise ValueError(f"{name} must be a rotation matrix (orthonormal, det +1)")
    return R


def _check_vector(x: np.ndarray, shape: tuple[int, ...], name: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be finite")
    return x


def _check_batch(x: np.ndarray, width: int, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim != 2 or x.shape[1] != width:
        raise ValueError(f"{name} must have shape (T, {width}), got {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name} must be finite")
    return x


class Baxter:
    """Kinematics of Baxter's right arm on the full model.  Use ``load_baxter()``.

    Thread-safe: every thread gets its own pinocchio ``Data``.
    """

    def __init__(self, urdf_path: Path | str | None = None) -> None:
        path = Path(urdf_path) if urdf_path is not None else find_baxter_urdf()
        self._model = pin.buildModelFromUrdf(str(path))
        model = self._model
        if not model.existFrame(GRIPPER_FRAME):
            raise ValueError(f"{path} has no frame {GRIPPER_FRAME!r}")
        self._gripper_id = model.getFrameId(GRIPPER_FRAME)
        self._local = threading.local()

        # Every movable joint (pinocchio joint 0 is the universe).
        self._joint_names = tuple(model.names[1:])
        self._joint_parents = tuple(int(model.parents[j]) - 1 for j in range(1, model.njoints))
        for name in RIGHT_ARM_JOINTS + LEFT_ARM_JOINTS:
            jid = model.getJointId(name)
            if jid >= model.njoints or model.nqs[jid] != 1:
                raise ValueError(f"{path}: joint {name!r} missing or not one-dimensional")
        self._arm_joint_indices = tuple(self._joint_names.index(n) for n in RIGHT_ARM_JOINTS)
        arm_ids = [model.getJointId(n) for n in RIGHT_ARM_JOINTS]
        self._arm_q_idx = np.array([model.idx_qs[j] for j in arm_ids])
        self._arm_v_idx = np.array([model.idx_vs[j] for j in arm_ids])

        # right_s0 turns about a vertical axis through this point, fixed to the torso.
        data = model.createData()
        pin.forwardKinematics(model, data, pin.neutral(model))
        self._p_base_shoulder = data.oMi[arm_ids[0]].translation.copy()
        self._p_base_shoulder.setflags(write=False)

        self._lower = model.lowerPositionLimit[self._arm_q_idx].copy()
        self._upper = model.upperPositionLimit[self._arm_q_idx].copy()
        self._lower.setflags(write=False)
        self._upper.setflags(write=False)

        # Full configuration with everything but the right arm at its fixed pose.
        q_base = pin.neutral(model)
        for name, value in zip(LEFT_ARM_JOINTS, Q_REST_LEFT, strict=True):
            q_base[model.idx_qs[model.getJointId(name)]] = value
        q_base[self._arm_q_idx] = Q_HOME_RIGHT
        self._q_base = q_base

        # liMi of the joints that never move, computed once.
        data = self._data
        pin.forwardKinematics(model, data, q_base)
        n = len(self._joint_names)
        self._fixed_R = np.array([data.liMi[j + 1].rotation for j in range(n)])
        self._fixed_p = np.array([data.liMi[j + 1].translation for j in range(n)])

    # --- model facts ---------------------------------------------------------------------------
    @property
    def model(self) -> pin.Model:
        """The pinocchio model (read it, do not modify it)."""
        return self._model

    @property
    def _data(self) -> pin.Data:
        data = getattr(self._local, "data", None)
        if data is None:
            data = self._model.createData()
            self._local.data = data
        return data

    @property
    def p_base_shoulder(self) -> np.ndarray:
        """Origin of the right_s0 joint (its axis is vertical). Shape: (3,)."""
        return self._p_base_shoulder

    @property
    def lower(self) -> np.ndarray:
        """Lower joint limits of the right arm.  Shape: (7,)."""
        return self._lower

    @property
    def upper(self) -> np.ndarray:
        """Upper joint limits of the right arm.  Shape: (7,)."""
        return self._upper

    @property
    def joint_names(self) -> tuple[str, ...]:
        """All movable joints in model order (J = 19 for Baxter)."""
        return self._joint_names

    @property
    def joint_parents(self) -> tuple[int, ...]:
        """Index into ``joint_names`` of each joint's parent joint, -1 for the base."""
        return self._joint_parents

    @property
    def arm_joint_indices(self) -> tuple[int, ...]:
        """Positions of ``RIGHT_ARM_JOINTS`` inside ``joint_names``."""
        return self._arm_joint_indices

    # --- forward kinematics --------------------------------------------------------------------
    def _full_q(self, q_arm: np.ndarray) -> np.ndarray:
        q = self._q_base.copy()
        q[self._arm_q_idx] = q_arm
        return q

    def _fk_se3(self, q_arm: np.ndarray) -> pin.SE3:
        data = self._data
        pin.forwardKinematics(self._model, data, self._full_q(q_arm))
        return pin.updateFramePlacement(self._model, data, self._gripper_id)

    def fk(self, q_arm: np.ndarray) -> np.ndarray:
        """Pose of the right gripper frame.  Shape: (7,) -> T_base_gripper (4, 4)."""
        q_arm = _check_vector(q_arm, (7,), "q_arm")
        return self._fk_se3(q_arm).homogeneous.copy()

    def fk_batch(self, q_arm: np.ndarray) -> np.ndarray:
        """Poses of the right gripper frame.  Shape: (T, 7) -> T_base_gripper (T, 4, 4)."""
        q_arm = _check_batch(q_arm, 7, "q_arm")
        out = np.empty((len(q_arm), 4, 4))
        for i, q in enumerate(q_arm):
            out[i] = self._fk_se3(q).homogeneous
        return out

    def frame_positions(self, q_arm: np.ndarray, frames: Sequence[str]) -> np.ndarray:
        """Base-frame origins of these frames (any of the model's, e.g. ARM_FRAMES) at each
        configuration of the right arm.  Shape: q_arm (T, 7) -> (T, len(frames), 3)."""
        q_arm = _check_batch(q_arm, 7, "q_arm")
        model, data = self._model, self._data
        for name in frames:
            if not model.existFrame(name):
                raise ValueError(f"the model has no frame {name!r}")
        ids = [model.getFrameId(name) for name in frames]
        out = np.empty((len(q_arm), len(ids), 3))
        for t, q in enumerate(q_arm):
            pin.forwardKinematics(model, data, self._full_q(q))
            for k, frame_id in enumerate(ids):
                out[t, k] = pin.updateFramePlacement(model, data, frame_id).translation
        return out

    def local_joint_poses(self, q_arm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pose of every joint frame relative to its parent joint frame (pinocchio ``liMi``).

        The left arm is at ``Q_REST_LEFT``, head and fingers at 0.  Quaternions are w first and
        have w >= 0.  Shape: q_arm (T, 7) -> (wxyz (T, J, 4), xyz (T, J, 3)).
        """
        q_arm = _check_batch(q_arm, 7, "q_arm")
        n_t = len(q_arm)
        R = np.broadcast_to(self._fixed_R, (n_t, *self._fixed_R.shape)).copy()
        xyz = np.broadcast_to(self._fixed_p, (n_t, *self._fixed_p.shape)).copy()
        model, data = self._model, self._data
        pin_ids = [j + 1 for j in self._arm_joint_indices]
        for t, q in enumerate(q_arm):
            pin.forwardKinematics(model, data, self._full_q(q))
            for col, jid in zip(self._arm_joint_indices, pin_ids, strict=True):
                liMi = data.liMi[jid]
                R[t, col] = liMi.rotation
                xyz[t, col] = liMi.translation
        xyzw = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat()
        wxyz = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
        wxyz *= np.where(wxyz[:, :1] < 0, -1.0, 1.0)  # one sign convention: w >= 0
        return wxyz.reshape(n_t, -1, 4), xyz

    # --- inverse kinematics --------------------------------------------------------------------
    def _solve(self, T_target: pin.SE3, q: np.ndarray) -> tuple[np.ndarray, float, float, int]:
        """DLS iterations from q.  Returns (q, position error, orientation error, iterations)."""
        model, data, fid = self._model, self._data, self._gripper_id
        p_target = T_target.translation
        for iteration in range(IK_MAX_ITERATIONS + 1):
            q_full = self._full_q(q)
            # One pass gives both the placements and the joint Jacobians.
            pin.computeJointJacobians(model, data, q_full)
            oMf = pin.updateFramePlacement(model, data, fid)
            err = pin.log6(oMf.actInv(T_target)).vector
            d = oMf.translation - p_target
            pos_err = math.sqrt(d @ d)
            rot_err = math.sqrt(err[3:] @ err[3:])
            if pos_err < IK_STOP_POSITION and rot_err < IK_STOP_ORIENTATION:
                break
            if iteration == IK_MAX_ITERATIONS:
                break
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL)[:, self._arm_v_idx]
            dq = self._step(J, err, q)
            at_limit = ((q <= self._lower) & (dq < 0)) | ((q >= self._upper) & (dq > 0))
            if at_limit.any():
                # Clipping such a step would stall; re-plan it with those joints locked (<= 6
                # free joints leave no null space for the posture pull).
                free = ~at_limit
                dq = np.zeros(7)
                dq[free] = self._step(J[:, free], err, None)
            largest = np.abs(dq).max()
            if largest > IK_MAX_STEP:
                dq *= IK_MAX_STEP / largest
            q = np.clip(q + dq, self._lower, self._upper)
        return q, pos_err, rot_err, iteration

    def _step(self, J: np.ndarray, err: np.ndarray, q: np.ndarray | None) -> np.ndarray:
        """DLS task step; with ``q``, plus the posture pull inside the task's null space."""
        dq = J.T @ np.linalg.solve(J @ J.T + _DAMPING_6, err)
        if q is None:
            return dq
        # The exact null space of a 6x7 Jacobian is spanned by its signed 6x6 minors (a damped
        # projector would leak the posture pull into the task and stall convergence at ~1e-5 m).
        n = _MINOR_SIGNS * np.linalg.det(J[:, _MINOR_COLUMNS].transpose(1, 0, 2))
        nn = n @ n
        if nn > IK_SINGULAR_MINORS:
            dq += n * (n @ (IK_POSTURE_GAIN * (Q_HOME_RIGHT - q)) / nn)
        return dq

    def ik(
        self, p_base_gripper: np.ndarray, R_base_gripper: np.ndarray, q_init: np.ndarray
    ) -> np.ndarray:
        """Right-arm joints placing the gripper frame at the given pose.

        Shape: p_base_gripper (3,), R_base_gripper (3, 3), q_init (7,) -> q (7,).
        Raises IKError when, after ``IK_MAX_ITERATIONS`` (and the fallback walk from q_init), the
        position error exceeds ``IK_ACCEPT_POSITION`` or the orientation error
        ``IK_ACCEPT_ORIENTATION``.  The result always lies within ``lower``/``upper``.
        """
        p = _check_vector(p_base_gripper, (3,), "p_base_gripper")
        R = _check_rotation(R_base_gripper, "R_base_gripper")
        q0 = _check_vector(q_init, (7,), "q_init")
        return self._ik(p, R, q0)

    def _ik(self, p: np.ndarray, R: np.ndarray, q0: np.ndarray) -> np.ndarray:
        q0 = np.clip(q0, self._lower, self._upper)
        T_target = pin.SE3(R, p)
        q, pos_err, rot_err, iterations = self._solve(T_target, q0)
        if pos_err <= IK_ACCEPT_POSITION and rot_err <= IK_ACCEPT_ORIENTATION:
            return q
        # A far target can trap the direct solve against a joint limit; walking there in small
        # Cartesian steps (continuation) follows the arm's self-motion and usually succeeds.
        q_walk = self._continuation(T_target, q0)
        if q_walk is not None:
            return q_walk
        raise IKError(
            f"IK did not reach p_base_gripper={np.round(p, 4).tolist()} after {iterations} "
            f"iterations: position error {pos_err * 1000:.1f} mm "
            f"(limit {IK_ACCEPT_POSITION * 1000:.1f} mm), orientation error {rot_err:.3f} rad "
            f"(limit {IK_ACCEPT_ORIENTATION} rad); the target is probably out of reach"
        )

    def _continuation(self, T_target: pin.SE3, q0: np.ndarray) -> np.ndarray | None:
        T_start = self._fk_se3(q0).copy()
        delta = pin.log6(T_start.actInv(T_target)).vector
        n_steps = max(
            1,
            math.ceil(np.linalg.norm(T_target.translation - T_start.translation) / IK_WALK_STEP),
            math.ceil(np.linalg.norm(delta[3:]) / IK_WALK_ANGLE),
        )
        q = q0
        for k in range(1, n_steps + 1):
            T_k = T_target if k == n_steps else T_start * pin.exp6(delta * (k / n_steps))
            q, pos_err, rot_err, _ = self._solve(T_k, q)
            if pos_err > IK_ACCEPT_POSITION or rot_err > IK_ACCEPT_ORIENTATION:
                return None
        return q

    def ik_path(
        self, p_base_gripper: np.ndarray, R_base_gripper: np.ndarray, q_start: np.ndarray
    ) -> np.ndarray:
        """IK along a sampled Cartesian path at a fixed orientation, warm-started sample to sample.

        ``q_start`` is the configuration the arm is in when the path begins: the first sample is
        solved from it, each later one from the previous solution.  Raises IKError when a sample
        is unreachable or any joint would move more than ``PATH_MAX_JOINT_STEP`` between
        consecutive configurations (q_start included): that would be a visible jump.
        Shape: p_base_gripper (T, 3), R_base_gripper (3, 3), q_start (7,) -> q (T, 7).
        """
        p = _check_batch(p_base_gripper, 3, "p_base_gripper")
        if len(p) == 0:
            raise ValueError("p_base_gripper must hold at least one sample")
        R = _check_rotation(R_base_gripper, "R_base_gripper")
        q_prev = _check_vector(q_start, (7,), "q_start")
        out = np.empty((len(p), 7))
        for i, p_i in enumerate(p):
            try:
                q_i = self._ik(p_i, R, q_prev)
            except IKError as exc:
                raise IKError(f"path sample {i} of {len(p)}: {exc}") from exc
            jump = np.abs(q_i - q_prev)
            if jump.max() > PATH_MAX_JOINT_STEP:
                joint = RIGHT_ARM_JOINTS[int(jump.argmax())]
                raise IKError(
                    f"path sample {i} of {len(p)}: joint {joint} jumps {jump.max():.3f} rad "
                    f"(limit {PATH_MAX_JOINT_STEP} rad) from the previous configuration; "
                    "sample the path more densely or it crosses a singular/limit region"
                )
            out[i] = q_i
            q_prev = q_i
        return out


@functools.cache
def load_baxter() -> Baxter:
    """The Baxter model, loaded once per process."""
    return Baxter()


__all__ = [
    "BASE_HEIGHT_IN_WORLD",
    "GRIPPER_FRAME",
    "IK_ACCEPT_ORIENTATION",
    "IK_ACCEPT_POSITION",
    "LEFT_ARM_JOINTS",
    "OBJECT_SIZE",
    "PATH_MAX_JOINT_STEP",
    "Q_HOME_RIGHT",
    "Q_REST_LEFT",
    "RIGHT_ARM_JOINTS",
    "TABLE",
    "Baxter",
    "IKError",
    "Table",
    "find_baxter_urdf",
    "load_baxter",
]
