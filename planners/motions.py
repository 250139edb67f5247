"""Every motion of a study, planned once and cached on disk.

A motion is (layout, target, planner): the planner's Cartesian path from the home gripper
position to the target object, then the timed joint trajectory (Baxter IK, fixed downward
gripper, continuity checks) with its section cuts. ``study_motions`` computes the motions a
study needs and keeps each as one JSON file named by a hash of everything it depends on
(layout objects, planner and its parameters, start configuration, timing, code format), so a
warm start only reads files and any change to an input computes a fresh entry.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from planners.baxter import Q_HOME_RIGHT, Baxter, load_baxter
from planners.bodden import plan_bodden
from planners.clutter import clutteredness
from planners.layouts import LAYOUT_UNIT, Layout
from planners.potential_field import plan_potential_field_result
from planners.straight import plan_straight_line
from planners.trajectory import (
    DEFAULT_N_SECTIONS,
    DEFAULT_RATE_HZ,
    DEFAULT_SECTION_CUT,
    DEFAULT_SECTION_TIMING,
    SECTION_CUTS,
    SECTION_TIMINGS,
    Trajectory,
    build_trajectory,
)
from planners.validity import MotionValidity, check_motion, format_failures

CACHE_FORMAT = "motion/4"  # 4: section cut rule and section timing are named choices
# What a stuck potential-field descent does in the study (planners.potential_field
# UNCONVERGED_CHOICES): the published code ends the path where the descent stopped ("stop");
# the study joins the target to it with a straight segment ("append") so every motion reaches
# its object. Such a motion is flagged by planners.validity (not converged; the segment may pass
# through other objects); the shipped layouts have no stuck descent.
PF_ON_UNCONVERGED = "append"
STRAIGHT_LINE_WAYPOINTS = 60
# Peak gripper speed of a study reach (m/s): even the shortest reach (0.37 m) gives sections of
# over a second to watch, and the arm's joints stay well inside their speed limits.
STUDY_PEAK_SPEED = 0.15
# The clutteredness that scales the potential field: the published formula (on positions in
# metres, LAYOUT_UNIT, as the paper's: its value depends on the unit).
PF_XI_VARIANT = "paper"
PROGRESS_WIDTH = 30
# The planners move a point, not an arm. With the gripper held pointing down, Baxter cannot bring
# it closer than about 0.26 m (horizontally) to the shoulder's vertical axis without the elbow
# reaching its limit, and the IK then jumps to another arm configuration. Waypoints inside this
# radius are pushed out radially before timing and IK (the margin keeps the curve between
# waypoints outside too); `Motion.workspace_shift` reports how far.
WORKSPACE_MIN_RADIUS = 0.30

# What to do when a motion fails the validity check (planners.validity) in study_motions.
ON_INVALID_CHOICES = ("ignore", "warn", "error")

# A planner gives its waypoints and whether it converged (None: the notion does not apply).
PlanFn = Callable[[np.ndarray, Layout, int, Mapping[str, Any]], tuple[np.ndarray, bool | None]]


def _straight(
    start: np.ndarray, layout: Layout, target_id: int, params: Mapping
) -> tuple[np.ndarray, bool | None]:
    n = int(params.get("n", STRAIGHT_LINE_WAYPOINTS))
    return plan_straight_line(start, layout.by_id(target_id).position, n), None


def _potential_field(
    start: np.ndarray, layout: Layout, target_id: int, params: Mapping
) -> tuple[np.ndarray, bool | None]:
    others = np.array([o.position for o in layout.objects if o.id != target_id]).reshape(-1, 3)
    xi = clutteredness(layout.positions, variant=PF_XI_VARIANT, unit=LAYOUT_UNIT)
    params = {"on_unconverged": PF_ON_UNCONVERGED, **params}
    result = plan_potential_field_result(
        start, layout.by_id(target_id).position, others, xi=xi, **params
    )
    return result.path, result.converged


def _bodden(
    start: np.ndarray, layout: Layout, target_id: int, params: Mapping
) -> tuple[np.ndarray, bool | None]:
    return plan_bodden(start, layout.by_id(target_id).position, layout.positions, **params), None


# Planner name -> Cartesian path planner. Shape: start (3,) -> (N, 3), base frame.
PLANNERS: Mapping[str, PlanFn] = {
    "straight_line": _straight,
    "potential_field": _potential_field,
    "bodden": _bodden,
}
# Planner name -> the name pages, reports and figures show (the registry's one spelling).
PLANNER_NAMES: Mapping[str, str] = {
    "straight_line": "Straight line",
    "potential_field": "Potential field (entropy-scaled)",
    "bodden": "Bodden et al.",
}


def planner_name(planner: str) -> str:
    """The display name of a planner of ``PLANNERS`` ("bodden" -> "Bodden et al."); a name the
    registry does not know is shown as it is."""
    return PLANNER_NAMES.get(planner, planner)


@dataclass(frozen=True)
class MotionRequest:
    """One motion to plan: reach for object ``target_id`` of ``layout`` with ``planner``."""

    layout: Layout
    target_id: int
    planner: str
    params: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise ValueError(
                f"unknown planner {self.planner!r}; valid planners: {', '.join(PLANNERS)}"
            )
        self.layout.by_id(self.target_id)  # ValueError naming the layout when unknown

    @property
    def label(self) -> str:
        return f"{self.layout.name} target {self.target_id} {self.planner}"

    @property
    def title(self) -> str:
        """The label with the target's own label, e.g. "cluttered-tools target J (id 10) bodden"."""
        obj = self.layout.by_id(self.target_id)
        return f"{self.layout.name} target {obj.label} (id {obj.id}) {self.planner}"


@dataclass(frozen=True, eq=False)
class Motion:
    """A planned motion: the planner's waypoints and the timed trajectory through them."""

    request: MotionRequest
    path: np.ndarray  # Shape: (N, 3), the planner's waypoints, kept in the arm's workspace
    trajectory: Trajectory
    key: str
    workspace_shift: float = 0.0  # m, largest move of a waypoint by keep_in_workspace
    converged: bool | None = None  # the potential field's descents converged (None: other planner)

    def validity(self, *, min_section_duration: float = 0.0) -> MotionValidity:
        """The validity check (planners.validity) of the trajectory as the robot plays it."""
        return check_motion(
            self.trajectory.p_base_gripper,
            self.request.layout,
            self.request.target_id,
            converged=self.converged,
            section_durations=self.trajectory.section_durations(),
            min_section_duration=min_section_duration,
        )


@dataclass(frozen=True)
class Timing:
    """How paths become trajectories (part of every cache key); see planners.trajectory for
    ``section_cut`` (where sections end) and ``section_timing`` (rest to rest or continuous)."""

    rate_hz: float = DEFAULT_RATE_HZ
    peak_speed: float = STUDY_PEAK_SPEED
    n_sections: int = DEFAULT_N_SECTIONS
    section_cut: str = DEFAULT_SECTION_CUT
    section_timing: str = DEFAULT_SECTION_TIMING

    def __post_init__(self) -> None:
        if self.section_cut not in SECTION_CUTS:
            raise ValueError(
                f"section_cut must be one of {', '.join(SECTION_CUTS)}; got {self.section_cut!r}"
            )
        if self.section_timing not in SECTION_TIMINGS:
            raise ValueError(
                f"section_timing must be one of {', '.join(SECTION_TIMINGS)}; "
                f"got {self.section_timing!r}"
            )


def plan_path_converged(
    request: MotionRequest, *, start: np.ndarray
) -> tuple[np.ndarray, bool | None]:
    """The planner's Cartesian waypoints and whether it converged (None: not applicable).

    Shape: start (3,) -> (N, 3).
    """
    plan = PLANNERS[request.planner]
    path, converged = plan(start, request.layout, request.target_id, request.params)
    return np.asarray(path), converged


def plan_path(request: MotionRequest, *, start: np.ndarray) -> np.ndarray:
    """The planner's Cartesian waypoints for one request. Shape: start (3,) -> (N, 3)."""
    return plan_path_converged(request, start=start)[0]


def keep_in_workspace(
    path: np.ndarray, *, p_base_shoulder: np.ndarray, min_radius: float = WORKSPACE_MIN_RADIUS
) -> np.ndarray:
    """Push waypoints radially out to `min_radius` from the shoulder's vertical axis.

    Shape: path (N, 3), p_base_shoulder (3,) -> (N, 3); heights are kept.
    """
    path = np.array(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 3:
        raise ValueError(f"path must have shape (N, 3), got {path.shape}")
    if not min_radius > 0:
        raise ValueError(f"min_radius must be positive, got {min_radius!r}")
    offset = path[:, :2] - np.asarray(p_base_shoulder, dtype=float)[:2]
    radius = np.linalg.norm(offset, axis=1)
    inside = radius < min_radius
    if np.any(inside & (radius == 0)):
        raise ValueError("a waypoint lies on the shoulder axis: no direction to push it")
    path[inside, :2] -= offset[inside] * (1 - min_radius / radius[inside, None])
    return path


def motion_key(request: MotionRequest, *, q_start: np.ndarray, timing: Timing) -> str:
    """SHA-256 of everything the motion depends on."""
    document = {
        "format": CACHE_FORMAT,
        "objects": [
            [o.id, [float(v) for v in o.position]]
            for o in sorted(request.layout.objects, key=lambda o: o.id)
        ],
        "target": request.target_id,
        "planner": request.planner,
        "params": {k: request.params[k] for k in sorted(request.params)},
        "q_start": [float(v) for v in q_start],
        "timing": [
            timing.rate_hz,
            timing.peak_speed,
            timing.n_sections,
            timing.section_cut,
            timing.section_timing,
        ],
        "pf_xi_variant": PF_XI_VARIANT,
        "workspace_min_radius": WORKSPACE_MIN_RADIUS,
    }
    canonical = json.dumps(document, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(canonical.encode()).hexdigest()


def compute_motion(
    request: MotionRequest, *, baxter: Baxter, q_start: np.ndarray, timing: Timing
) -> Motion:
    """Plan one motion (no cache)."""
    T_base_start = baxter.fk(q_start)
    planned, converged = plan_path_converged(request, start=T_base_start[:3, 3])
    path = keep_in_workspace(planned, p_base_shoulder=baxter.p_base_shoulder)
    trajectory = build_trajectory(
        path,
        baxter=baxter,
        q_start=q_start,
        R_base_gripper=T_base_start[:3, :3],
        n_sections=timing.n_sections,
        rate_hz=timing.rate_hz,
        peak_speed=timing.peak_speed,
        section_cut=timing.section_cut,
        section_timing=timing.section_timing,
    )
    key = motion_key(request, q_start=q_start, timing=timing)
    shift = float(np.linalg.norm(path - planned, axis=1).max())
    return Motion(
        request=request,
        path=path,
        trajectory=trajectory,
        key=key,
        workspace_shift=shift,
        converged=converged,
    )


def _read(path: Path, request: MotionRequest, key: str) -> Motion | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        if data.get("key") != key:
            return None
        return Motion(
            request=request,
            path=np.array(data["path"], dtype=float),
            trajectory=Trajectory.from_dict(data["trajectory"]),
            key=key,
            workspace_shift=float(data["workspace_shift"]),
            converged=data["converged"],
        )
    except (OSError, ValueError, KeyError, TypeError):
        return None  # missing or damaged: plan it again


def _write(path: Path, motion: Motion) -> None:
    document = {
        "key": motion.key,
        "layout": motion.request.layout.name,
        "target": motion.request.target_id,
        "planner": motion.request.planner,
        "path": motion.path.tolist(),
        "workspace_shift": motion.workspace_shift,
        "converged": motion.converged,
        "trajectory": motion.trajectory.to_dict(),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            json.dump(document, handle)
        os.replace(tmp, path)  # readers never see a half-written entry
    finally:
        Path(tmp).unlink(missing_ok=True)


def _progress(stream: TextIO, done: int, total: int, label: str, started: float) -> None:
    filled = round(PROGRESS_WIDTH * done / total) if total else PROGRESS_WIDTH
    bar = "#" * filled + "-" * (PROGRESS_WIDTH - filled)
    elapsed = time.perf_counter() - started
    stream.write(f"\rplanning motions [{bar}] {done}/{total} {elapsed:5.1f}s {label[:48]:<48}")
    if done == total:
        stream.write("\n")
    stream.flush()


def study_motions(
    requests: Iterable[MotionRequest],
    *,
    cache_dir: str | os.PathLike[str],
    timing: Timing | None = None,
    q_start: np.ndarray | None = None,
    baxter: Baxter | None = None,
    progress: TextIO | None = sys.stderr,
    on_invalid: str = "warn",
    min_section_duration: float = 0.0,
) -> list[Motion]:
    """Every requested motion, from the disk cache where present, else planned and stored.

    A progress bar goes to ``progress`` (stderr; None for silence) while motions are computed.
    Raises the planner's or IK's error, naming the motion, if one cannot be planned.
    Every motion then gets the validity check (``check_motions``); ``on_invalid`` says what
    failures do: "warn" writes one line per failure, naming the motion, to stderr, "error"
    raises ValueError with those lines, "ignore" skips the check. A section shorter than
    ``min_section_duration`` seconds fails the check.
    """
    if on_invalid not in ON_INVALID_CHOICES:
        raise ValueError(f"on_invalid must be one of {ON_INVALID_CHOICES}, got {on_invalid!r}")
    timing = timing or Timing()
    q_start = Q_HOME_RIGHT if q_start is None else np.asarray(q_start, dtype=float)
    requests = list(requests)
    folder = Path(cache_dir) / "motions"
    motions: list[Motion | None] = []
    missing: list[int] = []
    for i, request in enumerate(requests):
        key = motion_key(request, q_start=q_start, timing=timing)
        motion = _read(folder / f"{key}.json", request, key)
        motions.append(motion)
        if motion is None:
            missing.append(i)
    if missing:
        baxter = baxter or load_baxter()
        started = time.perf_counter()
        for done, i in enumerate(missing):
            request = requests[i]
            if progress is not None:
                _progress(progress, done, len(missing), request.label, started)
            try:
                motion = compute_motion(request, baxter=baxter, q_start=q_start, timing=timing)
            except (ValueError, RuntimeError) as exc:
                if progress is not None:
                    progress.write("\n")
                raise type(exc)(f"{request.label}: {exc}") from exc
            _write(folder / f"{motion.key}.json", motion)
            motions[i] = motion
        if progress is not None:
            _progress(progress, len(missing), len(missing), "done", started)
    ready = [m for m in motions if m is not None]
    if on_invalid != "ignore":
        failures = format_failures(check_motions(ready, min_section_duration=min_section_duration))
        if failures and on_invalid == "error":
            raise ValueError(f"invalid motions:\n{failures}")
        if failures:
            sys.stderr.write(f"warning: invalid motions:\n{failures}\n")
    return ready


def check_motions(
    motions: Iterable[Motion], *, min_section_duration: float = 0.0
) -> list[tuple[str, MotionValidity]]:
    """The validity check of every motion, each with its title (layout, target label, planner)."""
    return [
        (m.request.title, m.validity(min_section_duration=min_section_duration)) for m in motions
    ]


__all__ = [
    "CACHE_FORMAT",
    "PLANNERS",
    "Motion",
    "MotionRequest",
    "ON_INVALID_CHOICES",
    "Timing",
    "check_motions",
    "compute_motion",
    "keep_in_workspace",
    "motion_key",
    "plan_path",
    "plan_path_converged",
    "study_motions",
]
