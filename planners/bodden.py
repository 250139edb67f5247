"""Legible reach of Bodden et al. (2018), the study's "state-of-the-art" planner.

An end-effector particle moves through ``N`` keyframes ``x_0 .. x_{N-1}`` (start and goal
included, both held by equality constraints).  SLSQP, seeded with the straight line (by default;
see ``BoddenParams.initial_guess``), minimises

    J = w_v sum_{t>=1} |x_t - x_{t-1}|^2                       (short, even steps)
      + w_G sum_{t>=1} |g - P_h(x_t, xdot_t, 1 - t/N)|^2       (observer predicts g early)
      + w_S sum_{t>=0} |g - x_t|^2                             (stay close to g)

with ``xdot_t = x_t - x_{t-1}`` (backward difference per keyframe, no time step).

Conventions, as in Bodden et al.'s public optimiser (``uwgraphics/trajectoryoptimizer-public``):
``t`` is the keyframe index ``0 .. N-1`` and ``N`` the number of keyframes, so the "remaining
fraction" handed to the heuristic is ``1 - t/N``: ``(N-1)/N`` at ``t = 1`` down to ``1/N`` at the
goal (never 0).  Terms that use the velocity skip ``t = 0``; the ``S`` term includes it (a
constant, since ``x_0`` is fixed).

Observer heuristics ``P_h`` (registry ``HEURISTICS``); every one returns a point of the goal set
(``GoalSet``: the objects' convex hull in x-y -- for a row, the segment between its end objects --
at the goal-plane height, the objects' mean z; so a prediction's height never pulls the particle):

``"point_position"`` (default, used in the study)
    the particle itself projected onto the goal set; the fraction is unused.
``"velocity"``
    the velocity extrapolated over the remaining fraction of the motion, ``x_t + r N xdot_t``
    (``r N = N - t`` keyframe steps), then projected onto the goal set.  On the evenly spaced
    straight line this lands one step past ``g``.
``"pointing"``
    (optional variant; a particle has no pointing axis, so its motion direction stands in) the
    ray ``x_t + s xdot_t`` hits the goal plane after ``s = h / (-xdot_z)`` steps (``h`` = height
    above the plane); ``s`` is capped at ``N`` steps (level or rising motion looks ``N`` steps
    ahead) and is 0 at or below the plane; the hit point is projected onto the goal set.

Gradients are analytic.  The projection is piecewise linear (identity inside the hull, the edge's
tangent on an edge, zero at a vertex or a clamped end of a row), so ``J`` is continuous with kinks.

Failure: when SLSQP reports no success, the lowest-objective iterate (the seed itself not
counted) whose endpoints hold within ``FEASIBILITY_TOL`` is returned if it is not worse than the
straight-line seed; otherwise ``RuntimeError`` carries the solver's message.  The returned path's
endpoints are set exactly to ``start`` and ``target`` (they hold within the solver's tolerance).

Cost: about 30 SLSQP iterations, 6-20 ms per path for the study row.  Nearly all of it is
scipy's SLSQP core (LAPACK); with multi-threaded OpenBLAS on a busy machine that core slows down
about tenfold (``OPENBLAS_NUM_THREADS=1`` avoids it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import minimize
from scipy.spatial import ConvexHull, QhullError

from planners.checks import point3
from planners.straight import plan_straight_line

N_KEYFRAMES = 15
W_V = 75.0  # path velocity weight
W_G = 7.5  # prediction-to-goal weight
W_S = 0.75  # end-effector-to-goal weight (w_G / 10 in the public example)
MAX_ITER = 200
TOL = 1e-6  # SLSQP's accuracy (scipy's ``ftol``)
DEFAULT_HEURISTIC = "point_position"

TARGET_MATCH_TOL = 1e-9  # m: the target must be one of the objects within this
FEASIBILITY_TOL = 1e-6  # m: endpoint error allowed for a fallback iterate
COINCIDENT_TOL = 1e-12  # m: objects' x-y spread below this is a single goal point
COLLINEAR_RTOL = 1e-9  # spread across / along the principal axis below this is a row
INSIDE_TOL = 1e-12  # m: points this close outside an edge still count as inside the hull
POINTING_MAX_LOOKAHEAD = 1.0  # pointing ray looks at most this many whole motions (N steps) ahead

MIN_KEYFRAMES = 3  # at least one free keyframe between start and goal
# Where the observer's prediction lies (BoddenParams.prediction):
PREDICTION_GOAL_SET = "goal_set"  # default: the objects' convex hull at the goal plane
PREDICTION_STUDY_LINE = "study_line"  # the published study script's prediction function
PREDICTIONS = (PREDICTION_GOAL_SET, PREDICTION_STUDY_LINE)
# Its height term P_z = z_ref - clamp(x_z - z_ref, lo, hi) (the script: -clamp(z, -0.03, 0.112)).
STUDY_HEIGHT_CLAMP = (-0.03, 0.112)  # m
STUDY_HEIGHT_REFERENCE = 0.0  # m: z_ref, the frame's origin as in the script's formula
# The optimiser's starting keyframes (BoddenParams.initial_guess):
INITIAL_STRAIGHT_LINE = "straight_line"  # default: the straight line start -> target
INITIAL_ZERO = "zero"  # every keyframe at the origin, as Bodden's optimiser and the study code
INITIAL_GUESSES = (INITIAL_STRAIGHT_LINE, INITIAL_ZERO)


@dataclass(frozen=True)
class BoddenParams:
    """Weights and solver settings (names after the spec's ``w_v``, ``w_G``, ``w_S``).

    Variants of the published study code (defaults unchanged):

    * ``prediction`` ("goal_set"): where the observer heuristic's prediction lies.
      "goal_set" projects onto the objects' convex hull at the goal plane (see ``GoalSet``).
      "study_line" is the study script's prediction function: x-y clamped onto the fixed line
      of objects (the segment between the two extreme objects along their principal axis; the
      row itself for the study row) and the height term
      P_z = z_ref - clamp(x_z - z_ref, lo, hi) with (lo, hi) = ``study_height_clamp`` and
      z_ref = ``study_height_reference`` (0: the script's -clamp(z, -0.03, 0.112) literally,
      in this frame).  It rewards hovering; the script's own frame is not documented.
    * ``initial_guess`` ("straight_line"): SLSQP's starting keyframes; "zero" puts them all at
      the origin, as Bodden's public optimiser and the study code do.
    """

    n_keyframes: int = N_KEYFRAMES
    w_v: float = W_V
    w_G: float = W_G
    w_S: float = W_S
    max_iter: int = MAX_ITER
    tol: float = TOL
    prediction: str = PREDICTION_GOAL_SET
    initial_guess: str = INITIAL_STRAIGHT_LINE
    study_height_clamp: tuple[float, float] = STUDY_HEIGHT_CLAMP
    study_height_reference: float = STUDY_HEIGHT_REFERENCE

    def __post_init__(self) -> None:
        if self.prediction not in PREDICTIONS:
            raise ValueError(f"prediction must be one of {PREDICTIONS}, got {self.prediction!r}")
        if self.initial_guess not in INITIAL_GUESSES:
            raise ValueError(
                f"initial_guess must be one of {INITIAL_GUESSES}, got {self.initial_guess!r}"
            )
        clamp = tuple(float(v) for v in self.study_height_clamp)
        if len(clamp) != 2 or not all(map(math.isfinite, clamp)) or not clamp[0] < clamp[1]:
            raise ValueError(
                f"study_height_clamp must be (lo, hi) with lo < hi, got {self.study_height_clamp!r}"
            )
        object.__setattr__(self, "study_height_clamp", clamp)
        if not math.isfinite(float(self.study_height_reference)):
            raise ValueError("study_height_reference must be finite")
        object.__setattr__(self, "study_height_reference", float(self.study_height_reference))
        for name, low in (("n_keyframes", MIN_KEYFRAMES), ("max_iter", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                raise ValueError(f"{name} must be an integer, got {value!r}")
            if value < low:
                raise ValueError(f"{name} must be at least {low}, got {value}")
            object.__setattr__(self, name, int(value))
        for name in ("w_v", "w_G", "w_S", "tol"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.number):
                raise ValueError(f"{name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
            if name == "tol" and value <= 0:
                raise ValueError(f"tol must be positive, got {value}")
            if value < 0:
                raise ValueError(f"{name} must not be negative, got {value}")
            object.__setattr__(self, name, float(value))


PARAM_NAMES: tuple[str, ...] = tuple(f.name for f in fields(BoddenParams))


@dataclass(frozen=True, eq=False)
class GoalSet:
    """Where an observer may predict the goal: the objects' x-y convex hull at height ``z``.

    ``vertices`` Shape: (V, 2): one point (all objects coincide in x-y), two (collinear objects:
    the segment between the extreme ones) or a counter-clockwise polygon.  ``z`` is the mean of
    the objects' heights (the table plane in the study layouts, where all objects share one z).
    """

    vertices: np.ndarray
    z: float

    @classmethod
    def from_objects(cls, objects: npt.ArrayLike) -> GoalSet:
        """Shape: objects (M, 3), M >= 1, finite."""
        xy = np.asarray(objects, dtype=float)[:, :2]
        z = float(np.mean(np.asarray(objects, dtype=float)[:, 2]))
        spread = xy - xy.mean(axis=0)
        _, sv, vt = np.linalg.svd(spread, full_matrices=False)
        if sv[0] <= COINCIDENT_TOL:
            return cls(xy.mean(axis=0, keepdims=True), z)
        along = spread @ vt[0]
        row = xy[[int(np.argmin(along)), int(np.argmax(along))]]
        if len(sv) < 2 or sv[1] <= COLLINEAR_RTOL * sv[0]:
            return cls(row, z)
        try:
            hull = ConvexHull(xy)
        except QhullError:  # nearly collinear beyond qhull's precision: a row after all
            return cls(row, z)
        return cls(xy[hull.vertices], z)  # scipy lists 2-D hull vertices counter-clockwise

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest goal-set point of each point (x-y), at height ``z``, and its Jacobian.

        Shape: points (K, 3) -> projected (K, 3), Jacobian d projected / d point (K, 3, 3).
        """
        p = np.asarray(points, dtype=float)[:, :2]
        k = len(p)
        out = np.empty((k, 3))
        out[:, 2] = self.z
        jac = np.zeros((k, 3, 3))
        verts = self.vertices
        if len(verts) == 1:
            out[:, :2] = verts[0]
            return out, jac
        starts = verts[:1] if len(verts) == 2 else verts
        edges = (verts[1:] - verts[:1]) if len(verts) == 2 else np.roll(verts, -1, axis=0) - verts
        len2 = np.einsum("ei,ei->e", edges, edges)
        rel = p[:, None, :] - starts[None]  # (K, E, 2)
        s = np.clip(np.einsum("kei,ei->ke", rel, edges) / len2, 0.0, 1.0)
        near = starts[None] + s[..., None] * edges[None]  # nearest point on every edge
        best = np.argmin(np.einsum("kei,kei->ke", p[:, None] - near, p[:, None] - near), axis=1)
        rows = np.arange(k)
        out[:, :2] = near[rows, best]
        e = edges[best]
        on_edge = (s[rows, best] > 0.0) & (s[rows, best] < 1.0)  # at a vertex it does not move
        jac[:, :2, :2] = np.where(
            on_edge[:, None, None], e[:, :, None] * e[:, None, :] / len2[best][:, None, None], 0.0
        )
        if len(verts) > 2:
            cross = edges[None, :, 0] * rel[..., 1] - edges[None, :, 1] * rel[..., 0]
            inside = np.all(cross >= -INSIDE_TOL * np.sqrt(len2)[None], axis=1)
            out[inside, :2] = p[inside]
            jac[inside, :2, :2] = np.eye(2)
        return out, jac


@dataclass(frozen=True, eq=False)
class StudyLine:
    """The study script's prediction set: a segment of objects plus a clamped height term.

    ``ends`` Shape: (2, 2) (equal rows: a single point).  See ``BoddenParams.prediction``.
    """

    ends: np.ndarray
    clamp: tuple[float, float]
    reference: float

    @classmethod
    def from_objects(
        cls, objects: npt.ArrayLike, clamp: tuple[float, float], reference: float
    ) -> StudyLine:
        xy = np.asarray(objects, dtype=float)[:, :2]
        spread = xy - xy.mean(axis=0)
        _, sv, vt = np.linalg.svd(spread, full_matrices=False)
        if sv[0] <= COINCIDENT_TOL:
            return cls(np.repeat(xy.mean(axis=0, keepdims=True), 2, axis=0), clamp, reference)
        along = spread @ vt[0]
        return cls(xy[[int(np.argmin(along)), int(np.argmax(along))]], clamp, reference)

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Shape: points (K, 3) -> prediction (K, 3), Jacobian (K, 3, 3)."""
        p = np.asarray(points, dtype=float)
        k = len(p)
        out = np.empty((k, 3))
        jac = np.zeros((k, 3, 3))
        a, edge = self.ends[0], self.ends[1] - self.ends[0]
        len2 = float(edge @ edge)
        if len2 > 0.0:
            u = (p[:, :2] - a) @ edge / len2
            s = np.clip(u, 0.0, 1.0)
            out[:, :2] = a + s[:, None] * edge
            inner = (u > 0.0) & (u < 1.0)
            jac[inner, :2, :2] = np.outer(edge, edge) / len2
        else:
            out[:, :2] = a
        h = p[:, 2] - self.reference
        lo, hi = self.clamp
        out[:, 2] = self.reference - np.clip(h, lo, hi)
        jac[(h > lo) & (h < hi), 2, 2] = -1.0
        return out, jac


Heuristic = Callable[
    [np.ndarray, np.ndarray, np.ndarray, GoalSet, int], tuple[np.ndarray, np.ndarray, np.ndarray]
]
"""``(x, xdot, fraction, goal_set, n_keyframes) -> (P, dP/dx_t, dP/dx_{t-1})``.

Shape: x, xdot (K, 3), fraction (K,) -> P (K, 3), both Jacobians (K, 3, 3).
"""


def _point_position(
    x: np.ndarray, v: np.ndarray, fraction: np.ndarray, goal: GoalSet, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    pred, jac = goal.project(x)
    return pred, jac, np.zeros_like(jac)


def _velocity(
    x: np.ndarray, v: np.ndarray, fraction: np.ndarray, goal: GoalSet, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    steps = fraction * n  # remaining fraction of the motion, in keyframe steps
    pred, jac = goal.project(x + steps[:, None] * v)
    # x + k (x_t - x_{t-1}) = (1 + k) x_t - k x_{t-1}
    return pred, jac * (1.0 + steps)[:, None, None], -jac * steps[:, None, None]


def _pointing(
    x: np.ndarray, v: np.ndarray, fraction: np.ndarray, goal: GoalSet, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    k = len(x)
    cap = POINTING_MAX_LOOKAHEAD * n
    height = x[:, 2] - goal.z
    descent = -v[:, 2]
    steps = np.where(height > 0.0, cap, 0.0)
    d_steps_dx = np.zeros((k, 3))
    d_steps_dv = np.zeros((k, 3))
    # The ray reaches the plane within the cap; continuous with the cap as descent -> 0.
    ray = (height > 0.0) & (descent * cap > height)
    steps[ray] = height[ray] / descent[ray]
    d_steps_dx[ray, 2] = 1.0 / descent[ray]
    d_steps_dv[ray, 2] = height[ray] / descent[ray] ** 2
    pred, jac = goal.project(x + steps[:, None] * v)
    eye = np.eye(3)[None]
    dhit_dx = eye + v[:, :, None] * d_steps_dx[:, None, :]
    dhit_dv = steps[:, None, None] * eye + v[:, :, None] * d_steps_dv[:, None, :]
    return pred, jac @ (dhit_dx + dhit_dv), -(jac @ dhit_dv)


HEURISTICS: Mapping[str, Heuristic] = MappingProxyType(
    {"point_position": _point_position, "velocity": _velocity, "pointing": _pointing}
)


def project_onto_goal_set(points: npt.ArrayLike, objects: npt.ArrayLike) -> np.ndarray:
    """The point-position prediction: each point projected onto the objects' goal set.

    Shape: points (K, 3) or (3,), objects (M, 3) -> same shape as ``points``.
    """
    pts = np.asarray(points, dtype=float)
    single = pts.shape == (3,)
    pts = pts[None] if single else pts
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must have shape (3,) or (K, 3), got {np.shape(points)}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("points must be finite")
    projected, _ = GoalSet.from_objects(_check_objects(objects)).project(pts)
    return projected[0] if single else projected


def _check_objects(value: Any) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3 or len(arr) == 0:
        raise ValueError(f"objects must have shape (M, 3) with M >= 1, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("objects must be finite")
    return arr


def _check_heuristic(name: Any) -> Heuristic:
    if not isinstance(name, str) or name not in HEURISTICS:
        raise ValueError(f"unknown heuristic {name!r}; valid: {', '.join(HEURISTICS)}")
    return HEURISTICS[name]


def _check_target_in_objects(target: np.ndarray, objects: np.ndarray) -> None:
    if np.min(np.linalg.norm(objects - target, axis=1)) > TARGET_MATCH_TOL:
        raise ValueError(
            f"target {target.tolist()} is not one of the objects (within {TARGET_MATCH_TOL} m)"
        )


def _goal_set(objects: np.ndarray, p: BoddenParams) -> Any:
    """The prediction set the heuristics project onto (``GoalSet`` or ``StudyLine``)."""
    if p.prediction == PREDICTION_STUDY_LINE:
        return StudyLine.from_objects(objects, p.study_height_clamp, p.study_height_reference)
    return GoalSet.from_objects(objects)


def _params_from(overrides: Mapping[str, Any]) -> BoddenParams:
    unknown = sorted(set(overrides) - set(PARAM_NAMES))
    if unknown:
        raise ValueError(f"unknown parameter(s) {unknown}; valid: {', '.join(PARAM_NAMES)}")
    return BoddenParams(**overrides)


def _objective(
    path: np.ndarray, target: np.ndarray, goal: GoalSet, heuristic: Heuristic, p: BoddenParams
) -> tuple[float, np.ndarray]:
    """J and dJ/dpath.  Shape: path (N, 3) -> (float, (N, 3))."""
    n = len(path)
    step = path[1:] - path[:-1]  # xdot_t for t = 1 .. N-1
    fraction = 1.0 - np.arange(1, n) / n
    pred, d_now, d_prev = heuristic(path[1:], step, fraction, goal, n)
    miss = target - pred
    gap = target - path
    value = (
        p.w_v * np.einsum("ti,ti->", step, step)
        + p.w_G * np.einsum("ti,ti->", miss, miss)
        + p.w_S * np.einsum("ti,ti->", gap, gap)
    )
    grad = -2.0 * p.w_S * gap
    grad[1:] += 2.0 * p.w_v * step
    grad[:-1] -= 2.0 * p.w_v * step
    grad[1:] -= 2.0 * p.w_G * np.einsum("ti,tij->tj", miss, d_now)
    grad[:-1] -= 2.0 * p.w_G * np.einsum("ti,tij->tj", miss, d_prev)
    return float(value), grad


def bodden_objective(
    path: npt.ArrayLike,
    target: npt.ArrayLike,
    objects: npt.ArrayLike,
    *,
    heuristic: str = DEFAULT_HEURISTIC,
    params: BoddenParams | None = None,
) -> float:
    """The objective ``J`` of a keyframed path (whatever its endpoints) for reaching ``target``.

    Shape: path (N, 3) with N = ``params.n_keyframes``, target (3,), objects (M, 3).
    """
    p = BoddenParams() if params is None else params
    if not isinstance(p, BoddenParams):
        raise ValueError(f"params must be a BoddenParams, got {type(p).__name__}")
    arr = np.asarray(path, dtype=float)
    if arr.shape != (p.n_keyframes, 3):
        raise ValueError(f"path must have shape ({p.n_keyframes}, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("path must be finite")
    goal_point = point3(target, "target")
    objs = _check_objects(objects)
    fn = _check_heuristic(heuristic)
    _check_target_in_objects(goal_point, objs)
    value, _ = _objective(arr, goal_point, _goal_set(objs, p), fn, p)
    return value


def plan_bodden(
    start: npt.ArrayLike,
    target: npt.ArrayLike,
    objects: npt.ArrayLike,
    *,
    heuristic: str = DEFAULT_HEURISTIC,
    **params: Any,
) -> np.ndarray:
    """Legible keyframes from ``start`` to ``target`` among ``objects`` (the whole goal set).

    ``params`` override ``BoddenParams`` fields by name.  Shape: start (3,), target (3,),
    objects (M, 3) -> (N, 3), N = ``n_keyframes``; row 0 is ``start``, row N-1 ``target``.
    Raises ``ValueError`` on bad input, ``RuntimeError`` when SLSQP fails (see module doc).
    """
    s = point3(start, "start")
    g = point3(target, "target")
    objs = _check_objects(objects)
    fn = _check_heuristic(heuristic)
    p = _params_from(params)
    if np.linalg.norm(s - g) <= TARGET_MATCH_TOL:
        raise ValueError(f"start and target coincide at {s.tolist()}: nothing to plan")
    _check_target_in_objects(g, objs)

    n = p.n_keyframes
    goal = _goal_set(objs, p)
    seed = (
        plan_straight_line(s, g, n)
        if p.initial_guess == INITIAL_STRAIGHT_LINE
        else np.zeros((n, 3))
    )
    ends = np.concatenate([s, g])
    # Endpoint constraints are linear: a constant Jacobian picking rows 0 and N-1.
    ends_jac = np.zeros((6, 3 * n))
    ends_jac[:3, :3] = np.eye(3)
    ends_jac[3:, -3:] = np.eye(3)

    def fun(flat: np.ndarray) -> tuple[float, np.ndarray]:
        value, grad = _objective(flat.reshape(n, 3), g, goal, fn, p)
        return value, grad.ravel()

    def endpoint_error(flat: np.ndarray) -> np.ndarray:
        return np.concatenate([flat[:3], flat[-3:]]) - ends

    best: dict[str, Any] = {"x": None, "f": math.inf}

    def record(flat: np.ndarray) -> None:
        if np.max(np.abs(endpoint_error(flat))) <= FEASIBILITY_TOL:
            value = fun(flat)[0]
            if value < best["f"]:
                best.update(x=np.array(flat, copy=True), f=value)

    result = minimize(
        fun,
        seed.ravel(),
        jac=True,
        method="SLSQP",
        constraints=[{"type": "eq", "fun": endpoint_error, "jac": lambda _x: ends_jac}],
        callback=record,
        options={"maxiter": p.max_iter, "ftol": p.tol},
    )
    feasible = np.max(np.abs(endpoint_error(result.x))) <= FEASIBILITY_TOL
    if result.success and feasible:
        flat = result.x
    else:
        record(result.x)
        if best["x"] is None or best["f"] > fun(seed.ravel())[0]:
            raise RuntimeError(f"SLSQP found no usable path: {result.message}")
        flat = best["x"]
    path = np.array(flat, dtype=float).reshape(n, 3)
    path[0], path[-1] = s, g  # exact endpoints, free of solver rounding
    return path
