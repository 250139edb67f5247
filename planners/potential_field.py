"""Entropy-scaled potential-field planner (paper Alg. 1, as in the authors' published code).

The end-effector point x descends from the start s to the target g::

    x_{k+1} = x_k - k_update * [ (1 - xi) * sum_j grad U_j(x_k) + k_attract * (x_k - g) ]

where j runs over the other (non-target) objects o_j and xi in (0, 1] is the clutteredness of the
scene (xi = 1: uncluttered, no repulsion at all).  Each object contributes two terms:

* planar (x, y only, at any height), active while rho <= rho0::

      grad_xy = psi * planar_gain * (1 - xi) * (1/rho0 - 1/rho) * (x - o)_xy / rho

  rho = |x - o|_xy, rho0 = |o - g|_xy, psi = 1 - asin(d_perp / |o - s|_xy) / (pi/2), d_perp the
  x-y distance of o from the (infinite) line through s and g.  (1 - xi) thus enters twice.
* vertical (z only), from an ellipsoid with foci f_1,2 = o -/+ a z_hat, H = |s_z - g_z| -
  height_margin, r = min(|o - g|, H), a = sqrt(H^2 - r^2); active while rho <= rho0 and x_z < s_z::

      grad_z = vertical_gain * (1/rho0 - 1/rho) * 2 (x_z - o_z) / rho

  rho = |x - f_1| + |x - f_2|, rho0 = min(|g - f_1| + |g - f_2|, 2 H).

The descent stops within ``goal_tolerance`` of its target or at ``max_points`` points (start
included).  The smoother then re-plans start -> each local z-maximum of that raw path -> target
(psi is taken on the line from the original start to the leg's goal; H, r, rho0 and the height
gate use the leg's own start and goal), which removes the up-and-over bumps, and finally drops
point i while d(i-1, i) + d(i, i+1) < ``smoother_min_spacing``.  See ``PotentialFieldParams``
for the settings that resolve what the paper and the spec leave open.  All positions are in one
Cartesian frame (metres, z up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from planners.checks import point3

# Published defaults (paper Alg. 1 / published code).
K_UPDATE = 0.2
K_ATTRACT = 0.45
PLANAR_GAIN = 0.025
VERTICAL_GAIN = 0.03
HEIGHT_MARGIN = 0.005  # m: the ellipsoids top out just below the start height
GOAL_TOLERANCE = 0.01  # m: a descent stops this close to its target
MAX_POINTS = 300  # points per descent, start included
SMOOTHER_MIN_SPACING = 0.03  # m: drop i when d(i-1, i) + d(i, i+1) is below this

# Settings for what the sources leave open (documented in PotentialFieldParams).
STALL_STEP = 0.0  # m: off, as published; e.g. 1e-6 stops descents stuck in a local minimum early
STALL_STEPS = 10  # ... once this many consecutive steps were shorter than stall_step
DISTANCE_FLOOR = 1e-9  # m: smallest rho divided by; keeps 1/rho finite on top of an object
# What happens when a descent stops (``max_points`` or a stall) farther than ``goal_tolerance``
# from its target, i.e. is stuck in a local minimum of the field:
UNCONVERGED_STOP = "stop"  # as published: the path ends where the descent stopped
UNCONVERGED_APPEND = "append"  # join the target to the stuck point with a straight segment
UNCONVERGED_ERROR = "error"  # raise PotentialFieldError, naming the descent's target
UNCONVERGED_CHOICES = (UNCONVERGED_STOP, UNCONVERGED_APPEND, UNCONVERGED_ERROR)


class PotentialFieldError(RuntimeError):
    """A descent stopped at ``max_points`` farther than ``goal_tolerance`` from its target."""


def _is_real(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float | np.integer | np.floating)


@dataclass(frozen=True)
class PotentialFieldParams:
    """Settings of ``plan_potential_field``; defaults are the published ones.

    Gains and limits (paper Alg. 1, published code):

    * ``k_update`` (0.2), ``k_attract`` (0.45): step factor and attraction gain.  Their product
      must lie in (0, 2), else the attraction alone diverges.
    * ``planar_gain`` (0.025), ``vertical_gain`` (0.03): repulsion gains (0 switches a term off).
    * ``height_margin`` (0.005 m): H = |s_z - g_z| - height_margin.
    * ``goal_tolerance`` (0.01 m), ``max_points`` (300): stop rule of every descent.
    * ``smoother_min_spacing`` (0.03 m): the smoother's point-dropping threshold.

    Choices the sources leave open:

    * ``smooth`` (True): apply the smoother.  False returns the raw descent (plus the target, see
      ``on_unconverged``); for analysis and tests.
    * ``strict_local_maxima`` (False): a local z-maximum is an interior point i with
      z[i-1] <= z[i] >= z[i+1] (as published; a flat run yields several maxima, which only splits
      a straight leg into collinear sub-legs).  True requires z[i-1] < z[i] >= z[i+1], i.e. a
      real bump.
    * ``monotone_height`` (True): after the re-plan, clamp each point's z to the running minimum
      of the heights before it (never below the target's z).  The re-plan removes the bumps of the
      raw path, but its legs can still rise slightly (a leg's ellipsoids can push it up, and a later
      maximum can be higher than an earlier one); the paper's claim "height only decreases" is
      enforced here.  x and y are untouched.
    * ``on_unconverged`` ("error"): what a descent that stops (``max_points``, or a stall, see
      ``stall_step``) farther than ``goal_tolerance`` from its target (a local minimum of the
      field) does.  "error" raises ``PotentialFieldError`` naming the target.  "stop" is the
      published behaviour: a stuck leg ends where it stopped, the next re-planned leg (if any)
      starts at its own waypoint, and when the last leg is stuck the path ends at its stuck
      point, short of the target.  "append" does the same but joins the target to the end with
      a straight segment (which may pass through other objects; see ``planners.validity``).
      ``plan_potential_field_result`` tells whether every leg converged.
    * ``stall_step`` (0 m, off): when > 0, a descent whose last ``STALL_STEPS`` steps were all
      shorter than this has settled in a local minimum and stops there (unconverged) instead of
      running on to ``max_points``.  That makes stuck descents 3-8x cheaper, but the published
      algorithm picks its re-planning waypoints (local z-maxima) on the full raw descent, flat
      tail included, so the path can differ (by up to 9 cm on the study's cluttered layout);
      hence off by default.
    * ``distance_floor`` (1e-9 m): rho values below it are raised to it before dividing, so a point
      exactly above an object (direction undefined) gets no planar push instead of inf/nan.

    Fixed choices (not settings; they follow from the geometry): H <= 0 (start not above the target
    by more than the margin) switches the vertical term off; an object at the target's x-y
    (rho0 = 0) gets no planar term; when start and target share x-y the start-to-target line is
    vertical, so d_perp = |o - s|_xy and psi = 0; an object at the start's x-y lies on the line,
    psi = 1.  The exact target is appended to the path before the point-dropping pass, so that
    pass treats it as the fixed end point and drops the then-redundant last descent point; the
    result ends exactly at the target.
    """

    k_update: float = K_UPDATE
    k_attract: float = K_ATTRACT
    planar_gain: float = PLANAR_GAIN
    vertical_gain: float = VERTICAL_GAIN
    height_margin: float = HEIGHT_MARGIN
    goal_tolerance: float = GOAL_TOLERANCE
    max_points: int = MAX_POINTS
    smoother_min_spacing: float = SMOOTHER_MIN_SPACING
    smooth: bool = True
    strict_local_maxima: bool = False
    monotone_height: bool = True
    on_unconverged: str = UNCONVERGED_ERROR
    stall_step: float = STALL_STEP
    distance_floor: float = DISTANCE_FLOOR

    def __post_init__(self) -> None:
        def real(name: str) -> float:
            value = getattr(self, name)
            if not _is_real(value) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
            return float(value)

        for name in ("k_update", "k_attract", "goal_tolerance", "distance_floor"):
            if real(name) <= 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        for name in (
            "planar_gain",
            "vertical_gain",
            "height_margin",
            "smoother_min_spacing",
            "stall_step",
        ):
            if real(name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if not self.k_update * self.k_attract < 2.0:
            raise ValueError(
                "k_update * k_attract must be < 2 (else the attraction alone diverges), got "
                f"{self.k_update * self.k_attract!r}"
            )
        if isinstance(self.max_points, bool) or not isinstance(self.max_points, int | np.integer):
            raise ValueError(f"max_points must be an integer, got {self.max_points!r}")
        if self.max_points < 2:
            raise ValueError(f"max_points must be >= 2, got {self.max_points!r}")
        for name in ("smooth", "strict_local_maxima", "monotone_height"):
            if not isinstance(getattr(self, name), bool | np.bool_):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")
        if self.on_unconverged not in UNCONVERGED_CHOICES:
            raise ValueError(
                f"on_unconverged must be one of {UNCONVERGED_CHOICES}, got {self.on_unconverged!r}"
            )
        for name in (f.name for f in fields(self)):
            value = getattr(self, name)
            if isinstance(value, np.generic):  # plain Python values: hashable, printable
                object.__setattr__(self, name, value.item())
        for name in ("k_update", "k_attract", "planar_gain", "vertical_gain", "height_margin"):
            object.__setattr__(self, name, float(getattr(self, name)))
        for name in ("goal_tolerance", "smoother_min_spacing", "distance_floor", "stall_step"):
            object.__setattr__(self, name, float(getattr(self, name)))
        object.__setattr__(self, "max_points", int(self.max_points))

    @classmethod
    def from_overrides(cls, **overrides: Any) -> PotentialFieldParams:
        """The defaults with ``overrides`` applied; ValueError naming the valid fields otherwise."""
        valid = [f.name for f in fields(cls)]
        unknown = sorted(set(overrides) - set(valid))
        if unknown:
            raise ValueError(
                f"unknown potential-field parameter(s) {unknown}; valid: {', '.join(valid)}"
            )
        return cls(**overrides)


def _obstacles(x: Any) -> np.ndarray:
    arr = np.array(x, dtype=float)
    if arr.shape == (0,):  # an empty list: no obstacles
        arr = arr.reshape(0, 3)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"obstacles must have shape (M, 3), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("obstacles must be finite")
    # A canonical order makes the sums over obstacles bit-identical for any input order.
    return arr[np.lexsort(arr.T[::-1])] if len(arr) > 1 else arr


def _xi(xi: Any) -> float:
    if not _is_real(xi):
        raise ValueError(f"xi must be a number, got {xi!r}")
    if not math.isfinite(xi):
        raise ValueError(f"xi must be finite, got {xi!r}")
    if not 0.0 < xi <= 1.0:
        raise ValueError(
            f"xi must lie in (0, 1], got {xi!r} (the published clutteredness is in m²: compute "
            'it on positions in metres, clutteredness(xy, variant="paper", unit="m"))'
        )
    return float(xi)


def _psi(origin: np.ndarray, target: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
    """Closeness of each object to the x-y line origin -> target, in [0, 1].  Shape: (M,)."""
    line = target[:2] - origin[:2]
    rel = obstacles[:, :2] - origin[:2]
    dist = np.hypot(rel[:, 0], rel[:, 1])
    length = math.hypot(line[0], line[1])
    if length > 0.0:
        d_perp = np.abs(rel[:, 0] * line[1] - rel[:, 1] * line[0]) / length
    else:  # vertical line: every object is its full x-y distance away from it
        d_perp = dist
    ratio = np.divide(d_perp, dist, out=np.zeros_like(dist), where=dist > 0.0)
    return 1.0 - np.arcsin(np.clip(ratio, 0.0, 1.0)) / (math.pi / 2.0)


def _descend(
    start: np.ndarray,
    goal: np.ndarray,
    obstacles: np.ndarray,
    origin: np.ndarray,
    xi: float,
    p: PotentialFieldParams,
) -> tuple[np.ndarray, bool]:
    """Raw potential-field descent start -> goal and whether it converged.  Shape: (T, 3).

    ``origin`` is the start of the whole plan: psi is measured from it, while H, rho0 and the
    height gate use this descent's own ``start`` and ``goal``.
    """
    n_max = p.max_points
    out = np.empty((n_max, 3))
    x0, x1, x2 = (float(v) for v in start)
    g0, g1, g2 = (float(v) for v in goal)
    out[0] = start
    tol2 = p.goal_tolerance**2
    step_attract = p.k_update * p.k_attract
    rep_scale = p.k_update * (1.0 - xi)  # (1 - xi) on the summed repulsion

    use_planar = use_vertical = False
    if len(obstacles) and rep_scale > 0.0:
        ox, oy, oz = obstacles[:, 0], obstacles[:, 1], obstacles[:, 2]
        floor = p.distance_floor
        # Planar: active where rho <= rho0 = |o - g|_xy; the second (1 - xi) sits in the gain.
        goal_xy = np.hypot(ox - g0, oy - g1)  # |o - g|_xy
        rho0_p = goal_xy
        planar_on = rho0_p > 0.0
        use_planar = p.planar_gain > 0.0 and bool(planar_on.any())
        if use_planar:
            inv_rho0_p = np.divide(1.0, rho0_p, out=np.zeros_like(rho0_p), where=planar_on)
            gain_p = p.planar_gain * (1.0 - xi) * _psi(origin, goal, obstacles)
            gain_p = np.where(planar_on, gain_p, 0.0)
            rho0_p = np.where(planar_on, rho0_p, -1.0)  # inactive: rho <= -1 never holds
        # Vertical: ellipsoid reaching from the object to the goal, topping out below the start.
        height = abs(float(start[2]) - g2) - p.height_margin
        use_vertical = p.vertical_gain > 0.0 and height > 0.0
        if use_vertical:
            r = np.minimum(np.linalg.norm(obstacles - goal, axis=1), height)
            a = np.sqrt(np.maximum(height * height - r * r, 0.0))
            f1z, f2z = oz - a, oz + a
            rho0_v = np.minimum(
                np.sqrt(goal_xy**2 + (g2 - f1z) ** 2) + np.sqrt(goal_xy**2 + (g2 - f2z) ** 2),
                2.0 * height,
            )
            inv_rho0_v = 1.0 / rho0_v
            gate_z = float(start[2])

    stall2 = p.stall_step * p.stall_step
    stalled = 0
    n = 1
    while n < n_max:
        e0, e1, e2 = x0 - g0, x1 - g1, x2 - g2
        if e0 * e0 + e1 * e1 + e2 * e2 <= tol2:
            break
        if stalled >= STALL_STEPS:
            return out[:n].copy(), False
        gx = gy = gz = 0.0
        if use_planar or use_vertical:
            dx, dy = x0 - ox, x1 - oy
            rho2 = dx * dx + dy * dy
            if use_planar:
                rho = np.sqrt(rho2)
                rho_c = np.maximum(rho, floor)
                c = np.where(rho <= rho0_p, gain_p * (inv_rho0_p - 1.0 / rho_c) / rho_c, 0.0)
                gx, gy = float(c @ dx), float(c @ dy)
            if use_vertical and x2 < gate_z:
                rho_v = np.sqrt(rho2 + (x2 - f1z) ** 2) + np.sqrt(rho2 + (x2 - f2z) ** 2)
                rho_vc = np.maximum(rho_v, floor)
                c = np.where(rho_v <= rho0_v, (inv_rho0_v - 1.0 / rho_vc) / rho_vc, 0.0)
                # (2x - f1 - f2)_z = 2 (x_z - o_z): the published gradient direction.
                gz = p.vertical_gain * float(c @ (2.0 * (x2 - oz)))
        d0 = rep_scale * gx + step_attract * e0
        d1 = rep_scale * gy + step_attract * e1
        d2 = rep_scale * gz + step_attract * e2
        stalled = stalled + 1 if d0 * d0 + d1 * d1 + d2 * d2 < stall2 else 0
        x0 -= d0
        x1 -= d1
        x2 -= d2
        out[n] = (x0, x1, x2)
        n += 1
    else:
        e0, e1, e2 = x0 - g0, x1 - g1, x2 - g2
        return out[:n].copy(), e0 * e0 + e1 * e1 + e2 * e2 <= tol2
    return out[:n].copy(), True


def _local_maxima(path: np.ndarray, strict: bool) -> np.ndarray:
    """Interior points that are local maxima of z.  Shape: (K, 3)."""
    z = path[:, 2]
    left = z[:-2] < z[1:-1] if strict else z[:-2] <= z[1:-1]
    is_max = left & (z[2:] <= z[1:-1])
    return path[1:-1][is_max]


def _drop_close_points(path: np.ndarray, min_spacing: float) -> np.ndarray:
    """Repeatedly drop interior i with d(i-1, i) + d(i, i+1) < min_spacing.  Shape: (T', 3).

    One pass scans left to right and, after dropping i, skips i + 1 (so two neighbours never go in
    the same pass): within a run of consecutive candidates every second one goes, starting with
    the first.  Passes repeat until none is dropped; the end points always stay.
    """
    while len(path) > 2:
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        cand = seg[:-1] + seg[1:] < min_spacing  # for interior points 1 .. T-2
        if not cand.any():
            break
        idx = np.flatnonzero(cand)
        run_start = np.ones(len(idx), dtype=bool)
        run_start[1:] = np.diff(idx) > 1
        first = np.maximum.accumulate(np.where(run_start, idx, 0))
        drop = idx[(idx - first) % 2 == 0] + 1
        keep = np.ones(len(path), dtype=bool)
        keep[drop] = False
        path = path[keep]
    return path


@dataclass(frozen=True, eq=False)
class PotentialFieldResult:
    """A planned potential-field path and how its descents ended.

    ``converged`` is True when every descent (the raw one and each re-planned leg) came within
    ``goal_tolerance`` of its goal; ``end_error`` is the distance of the path's last point from
    the target (0 unless ``on_unconverged`` is "stop" and the last leg is stuck);
    ``stuck_at`` holds the points where unconverged descents stopped.  Shape: path (T, 3),
    stuck_at (K, 3).
    """

    path: np.ndarray
    converged: bool
    end_error: float
    stuck_at: np.ndarray


def plan_potential_field_result(
    start: Any, target: Any, obstacles: Any, *, xi: float, **params: Any
) -> PotentialFieldResult:
    """``plan_potential_field`` plus whether its descents converged (see PotentialFieldResult)."""
    s = point3(start, "start")
    g = point3(target, "target")
    obs = _obstacles(obstacles)
    xi = _xi(xi)
    if np.array_equal(s, g):
        raise ValueError("start and target must differ")
    p = PotentialFieldParams.from_overrides(**params)
    stuck: list[np.ndarray] = []

    def descend(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, bool]:
        leg, converged = _descend(a, b, obs, s, xi, p)
        if not converged:
            if p.on_unconverged == UNCONVERGED_ERROR:
                raise PotentialFieldError(
                    f"descent from {a.tolist()} toward {b.tolist()} (target {g.tolist()}) "
                    f"stopped after {len(leg)} points {np.linalg.norm(leg[-1] - b):.4f} m from "
                    f"its goal (goal_tolerance {p.goal_tolerance} m); a local minimum of the field"
                )
            stuck.append(leg[-1].copy())
        return leg, converged

    raw, last_converged = descend(s, g)
    if p.smooth:
        maxima = _local_maxima(raw, p.strict_local_maxima)
        if len(maxima):
            waypoints = np.vstack([s, maxima, g])
            legs = [descend(a, b) for a, b in zip(waypoints[:-1], waypoints[1:], strict=True)]
            path = np.vstack([leg for leg, _ in legs])
            last_converged = legs[-1][1]
        else:  # the one re-planned leg s -> g would repeat the raw descent exactly
            path = raw
    else:
        path = raw
    reach = last_converged or p.on_unconverged == UNCONVERGED_APPEND
    if reach and not np.array_equal(path[-1], g):
        path = np.vstack([path, g])
    if p.smooth:
        if p.monotone_height:
            path = path.copy()
            path[:, 2] = np.maximum(np.minimum.accumulate(path[:, 2]), g[2])
            if reach:
                path[-1] = g
        path = _drop_close_points(path, p.smoother_min_spacing)
    return PotentialFieldResult(
        path=path,
        converged=not stuck,
        end_error=float(np.linalg.norm(path[-1] - g)),
        stuck_at=np.array(stuck, dtype=float).reshape(-1, 3),
    )


def plan_potential_field(
    start: Any, target: Any, obstacles: Any, *, xi: float, **params: Any
) -> np.ndarray:
    """Entropy-scaled potential-field path from ``start`` to ``target`` (paper Alg. 1).

    ``obstacles`` are the non-target objects (M may be 0; an empty list is accepted), ``xi`` the
    clutteredness in (0, 1].  ``params`` override ``PotentialFieldParams`` fields by name.
    The first point is ``start``; the last is exactly ``target`` unless a descent is stuck and
    ``on_unconverged`` is "stop" (then it is where the last descent stopped).  Pure: inputs are
    not modified and equal inputs give bit-identical paths (for any order of ``obstacles``).

    Shape: start (3,), target (3,), obstacles (M, 3) -> (T, 3), T >= 2.
    Raises ValueError for bad inputs or parameters, PotentialFieldError when a descent is stuck
    and ``on_unconverged`` is "error".
    """
    return plan_potential_field_result(start, target, obstacles, xi=xi, **params).path


__all__ = [
    "GOAL_TOLERANCE",
    "HEIGHT_MARGIN",
    "K_ATTRACT",
    "K_UPDATE",
    "MAX_POINTS",
    "PLANAR_GAIN",
    "SMOOTHER_MIN_SPACING",
    "VERTICAL_GAIN",
    "PotentialFieldError",
    "UNCONVERGED_APPEND",
    "UNCONVERGED_CHOICES",
    "UNCONVERGED_ERROR",
    "UNCONVERGED_STOP",
    "PotentialFieldParams",
    "PotentialFieldResult",
    "plan_potential_field",
    "plan_potential_field_result",
]
