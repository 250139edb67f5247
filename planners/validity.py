"""Is a planned motion physically valid?  A pure check of a gripper path against its layout.

The gripper is modelled as a sphere of radius ``GRIPPER_CLEARANCE_RADIUS`` around the gripper
point (the point every planner moves).  A motion is valid when

* the sphere never enters a non-target object: objects are ``OBJECT_SIZE`` cubes (axis-aligned
  boxes) or upright cylinders (diameter and height ``OBJECT_SIZE``) centred at their positions,
  and distances to them are exact (signed: negative inside);
* the path ends at the target, within ``END_TOLERANCE``;
* the potential field converged, when the planner reports it (``converged`` not None);
* every section lasts at least ``min_section_duration`` seconds, when section durations are given
  (a participant must see enough of a section to judge it).

The path is a polyline; each segment is sampled every ``SAMPLE_STEP`` at most, so a reported
clearance is at most ``SAMPLE_STEP / 2`` above the exact one (for a timed trajectory pass its
samples, ``Trajectory.p_base_gripper``, which follow the curve the robot plays).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from planners.baxter import OBJECT_SIZE
from planners.layouts import Layout, SceneObject

GRIPPER_CLEARANCE_RADIUS = 0.02  # m: the gripper's fingers around the gripper point
END_TOLERANCE = 0.01  # m: a path must end this close to the target (the field's goal_tolerance)
SAMPLE_STEP = 0.002  # m: longest step between the points checked along a segment


@dataclass(frozen=True, eq=False)
class MotionValidity:
    """The result of ``check_motion``.

    ``min_clearance`` is the smallest distance (m) between the gripper sphere and a non-target
    object (negative: it enters the object), ``closest_object`` that object's label and
    ``closest_point`` the path point where it happens (shape (3,)); both None when the layout has
    no other object (then ``min_clearance`` is inf).  ``end_error`` is the distance of the last
    point from the target; ``converged`` as reported by the planner (None: not applicable).
    ``failures`` holds one readable reason per failed condition; ``ok`` when there is none.
    """

    min_clearance: float
    closest_object: str | None
    closest_point: np.ndarray | None
    converged: bool | None
    end_error: float
    failures: tuple[str, ...]

    @property
    def ok(self) -> bool:
        return not self.failures


def densify(path: Any, step: float = SAMPLE_STEP) -> np.ndarray:
    """The polyline's points plus points on every segment at most ``step`` apart.

    Shape: (N, 3) -> (M, 3), M >= N.
    """
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 3 or len(path) < 1:
        raise ValueError(f"path must have shape (N, 3) with N >= 1, got {path.shape}")
    if not np.all(np.isfinite(path)):
        raise ValueError("path must be finite")
    if not step > 0:
        raise ValueError(f"step must be > 0, got {step!r}")
    parts = [path[:1]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        u = np.arange(1, n + 1)[:, None] / n
        parts.append(a + u * (b - a))
    return np.vstack(parts)


def object_distance(points: Any, obj: SceneObject, size: float = OBJECT_SIZE) -> np.ndarray:
    """Signed distance (m) from each point to the object's surface (negative inside).

    Cubes are axis-aligned boxes of side ``size``; cylinders stand upright with diameter and
    height ``size``.  Shape: (N, 3) -> (N,).
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3) - obj.position
    half = size / 2.0
    if obj.shape == "cube":
        q = np.abs(p) - half
    else:  # cylinder: radial and vertical excess
        q = np.c_[np.hypot(p[:, 0], p[:, 1]) - half, np.abs(p[:, 2]) - half]
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    return outside + inside


def check_motion(
    path: Any,
    layout: Layout,
    target_id: int,
    *,
    converged: bool | None = None,
    section_durations: Any = (),
    min_section_duration: float = 0.0,
    radius: float = GRIPPER_CLEARANCE_RADIUS,
    end_tolerance: float = END_TOLERANCE,
    step: float = SAMPLE_STEP,
) -> MotionValidity:
    """Check one gripper path (base frame) reaching for ``target_id`` of ``layout``.

    Shape: path (N, 3), section_durations (S,) seconds (empty: not checked).  See the module
    docstring for the conditions.
    """
    durations = np.asarray(section_durations, dtype=float).reshape(-1)
    if not np.all(np.isfinite(durations)) or np.any(durations < 0):
        raise ValueError("section_durations must be finite and >= 0")
    if isinstance(min_section_duration, bool) or not isinstance(
        min_section_duration, int | float | np.number
    ):
        raise ValueError(f"min_section_duration must be a number, got {min_section_duration!r}")
    if not (math.isfinite(min_section_duration) and min_section_duration >= 0):
        raise ValueError(
            f"min_section_duration must be finite and >= 0, got {min_section_duration!r}"
        )
    target = layout.by_id(target_id)
    points = densify(path, step)
    failures: list[str] = []
    best, best_obj, best_point = np.inf, None, None
    for obj in layout.objects:
        if obj.id == target_id:
            continue
        clearance = object_distance(points, obj) - radius
        i = int(np.argmin(clearance))
        if clearance[i] < best:
            best, best_obj, best_point = float(clearance[i]), obj, points[i].copy()
    if best_obj is not None and best < 0.0:
        where = ", ".join(f"{v:.3f}" for v in best_point)  # type: ignore[union-attr]
        failures.append(
            f"the gripper ({100 * radius:.1f} cm sphere) enters object {best_obj.label} "
            f"({best_obj.name}) by {100 * -best:.1f} cm at ({where}) m"
        )
    end_error = float(np.linalg.norm(points[-1] - target.position))
    if end_error > end_tolerance:
        failures.append(
            f"the path ends {100 * end_error:.1f} cm from target {target.label} "
            f"(tolerance {100 * end_tolerance:.1f} cm)"
        )
    if converged is False:
        failures.append("the potential-field descent did not converge (stuck in a local minimum)")
    short = [(k, d) for k, d in enumerate(durations, start=1) if d < min_section_duration]
    if short:
        listed = ", ".join(f"section {k} lasts {d:.2f} s" for k, d in short)
        failures.append(f"{listed} (minimum {min_section_duration:.2f} s)")
    return MotionValidity(
        min_clearance=best,
        closest_object=None if best_obj is None else best_obj.label,
        closest_point=best_point,
        converged=converged,
        end_error=end_error,
        failures=tuple(failures),
    )


def format_failures(checks: Sequence[tuple[str, MotionValidity]]) -> str:
    """One line per failed reason, each naming its motion; empty when all are valid."""
    return "\n".join(f"{label}: {reason}" for label, check in checks for reason in check.failures)


__all__ = [
    "END_TOLERANCE",
    "GRIPPER_CLEARANCE_RADIUS",
    "SAMPLE_STEP",
    "MotionValidity",
    "check_motion",
    "densify",
    "format_failures",
    "object_distance",
]
