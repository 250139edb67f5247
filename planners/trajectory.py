"""Timed joint trajectories for the study: a Cartesian path, smooth timing, IK, section cuts.

``build_trajectory`` turns a Cartesian gripper path (waypoints in the base frame) into samples at
``rate_hz``: over a stretch of arc length L, arc length follows a minimum-jerk profile
s(tau) = L (10 tau^3 - 15 tau^4 + 6 tau^5), whose peak speed is 1.875 L / D, so the duration
D = 1.875 L / peak_speed makes the peak Cartesian speed exactly ``peak_speed``.  The stretch is the
whole path or each section (``section_timing`` below).

Between waypoints the gripper follows a curve through every waypoint, parameterised by chord
length: x-y follow a natural cubic spline (tangents are continuous, so a planner's keyframe
polyline plays without corners), height follows a shape-preserving cubic (PCHIP), so a height
that only decreases along the waypoints (the potential field's) only decreases along the curve.
Both reproduce straight lines exactly.

The trajectory is split into ``n_sections`` sections; where the cuts fall and how the sections
are timed are two named choices (the paper says neither; the published study script answers both):

``section_cut``
    ``"waypoints"`` (the published study script): the script slices the list of N waypoints at
    floor(k N / n) and plays each slice as its own motion, so section k ends on the last waypoint
    of slice k, index floor(k N / n) - 1 (the next section starts there and passes the first
    waypoint of its slice).  ``"time"``: where one continuous minimum-jerk motion reaches k / n of
    its duration.  ``"arc_length"``: at k / n of the path's length.
``section_timing``
    ``"rest_to_rest"`` (the published study script): every section is its own minimum-jerk
    motion from rest to rest with the same peak speed, so the arm stops at each cut and the cut
    sample is exactly the cut point.  ``"continuous"``: one minimum-jerk motion over the whole
    path; the arm pauses on the sample nearest the cut's arc length (within half a sample step),
    and a cut's ``time``, ``time_fraction`` and ``arc_fraction`` are those of that sample.

Samples lie ``1 / rate_hz`` apart within each timed motion, which ends on one extra sample exactly
at its end (with rest-to-rest timing, at every cut too): the viewer plays a section by indexing
its samples at ``rate_hz`` from the section's start.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline, PchipInterpolator

from planners.baxter import RIGHT_ARM_JOINTS, Baxter

DEFAULT_N_SECTIONS = 3
SECTION_CUTS: tuple[str, ...] = ("waypoints", "time", "arc_length")
SECTION_TIMINGS: tuple[str, ...] = ("rest_to_rest", "continuous")
# What the published study script does (see the module docstring).
DEFAULT_SECTION_CUT = "waypoints"
DEFAULT_SECTION_TIMING = "rest_to_rest"
DEFAULT_RATE_HZ = 30.0
DEFAULT_PEAK_SPEED = 0.25  # m/s: a calm, realistic speed for Baxter reaching over a table
# Peak of d sigma / d tau for the minimum-jerk profile sigma = 10 tau^3 - 15 tau^4 + 6 tau^5.
MIN_JERK_PEAK_RATIO = 1.875
TIME_TOLERANCE = 1e-9  # s: samples closer than this to the end merge into the final sample
ROTATION_TOLERANCE = 1e-6
TRAJECTORY_FORMAT = "trajectory/1"
# Arc length of the interpolating curve is measured on this many points per waypoint segment.
ARC_SAMPLES_PER_SEGMENT = 64


@dataclass(frozen=True)
class SectionCut:
    """A pause between two sections: sample ``index`` of the trajectory, at ``time`` seconds."""

    index: int
    time: float
    time_fraction: float
    arc_fraction: float

    def __post_init__(self) -> None:
        if isinstance(self.index, bool) or not isinstance(self.index, int | np.integer):
            raise ValueError(f"cut index must be an integer, got {self.index!r}")
        for name in ("time", "time_fraction", "arc_fraction"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.number):
                raise ValueError(f"cut {name} must be a number, got {value!r}")
        if not math.isfinite(self.time) or self.time < 0:
            raise ValueError(f"cut time must be finite and >= 0, got {self.time!r}")
        for name in ("time_fraction", "arc_fraction"):
            value = getattr(self, name)
            if not math.isfinite(value) or not 0.0 <= value <= 1.0:
                raise ValueError(f"cut {name} must lie in [0, 1], got {value!r}")
        object.__setattr__(self, "index", int(self.index))
        object.__setattr__(self, "time", float(self.time))
        object.__setattr__(self, "time_fraction", float(self.time_fraction))
        object.__setattr__(self, "arc_fraction", float(self.arc_fraction))

    def to_dict(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "time": self.time,
            "time_fraction": self.time_fraction,
            "arc_fraction": self.arc_fraction,
        }


def _readonly(x: Any, name: str, shape_tail: tuple[int, ...]) -> np.ndarray:
    arr = np.array(x, dtype=float)
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != shape_tail:
        want = "(T" + "".join(f", {d}" for d in shape_tail) + ")"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Timed right-arm motion.  Arrays are read-only; compared by identity.

    Shapes: t (T,) seconds from 0, strictly increasing; p_base_gripper (T, 3); q (T, 7) in
    ``RIGHT_ARM_JOINTS`` order; cuts: the n_sections - 1 inner cuts, indices strictly increasing.
    """

    t: np.ndarray
    p_base_gripper: np.ndarray
    q: np.ndarray
    cuts: tuple[SectionCut, ...]

    def __post_init__(self) -> None:
        t = _readonly(self.t, "t", ())
        p = _readonly(self.p_base_gripper, "p_base_gripper", (3,))
        q = _readonly(self.q, "q", (7,))
        if len(t) < 2:
            raise ValueError(f"a trajectory needs at least 2 samples, got {len(t)}")
        if len(p) != len(t) or len(q) != len(t):
            raise ValueError(
                "t, p_base_gripper and q must have one row per sample, got "
                f"{len(t)}, {len(p)}, {len(q)}"
            )
        if t[0] != 0.0:
            raise ValueError(f"t must start at 0, got {t[0]}")
        if not np.all(np.diff(t) > 0):
            raise ValueError("t must be strictly increasing")
        cuts = tuple(self.cuts)
        if not all(isinstance(c, SectionCut) for c in cuts):
            raise ValueError("cuts must be SectionCut instances")
        indices = [c.index for c in cuts]
        if any(b <= a for a, b in zip(indices, indices[1:], strict=False)):
            raise ValueError(f"cut indices must be strictly increasing, got {indices}")
        if indices and (indices[0] < 1 or indices[-1] > len(t) - 2):
            raise ValueError(f"cut indices must lie inside 1..{len(t) - 2}, got {indices}")
        for c in cuts:
            if abs(c.time - t[c.index]) > TIME_TOLERANCE:
                raise ValueError(
                    f"cut at index {c.index} has time {c.time}, its sample is at {t[c.index]}"
                )
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "p_base_gripper", p)
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "cuts", cuts)

    @property
    def n_samples(self) -> int:
        return len(self.t)

    @property
    def n_sections(self) -> int:
        return len(self.cuts) + 1

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def section_slice(self, k: int) -> tuple[int, int]:
        """Sample range [start, stop] (both inclusive) of section k = 1..n_sections.

        Consecutive sections share their boundary sample (the pause).
        """
        if isinstance(k, bool) or not isinstance(k, int | np.integer):
            raise ValueError(f"section number must be an integer, got {k!r}")
        if not 1 <= k <= self.n_sections:
            raise ValueError(f"section number must lie in 1..{self.n_sections}, got {k}")
        bounds = self.section_bounds()
        return bounds[k - 1], bounds[k]

    def section_bounds(self) -> tuple[int, ...]:
        """Sample index where each section starts, then the last sample: (n_sections + 1,)."""
        return (0, *(c.index for c in self.cuts), self.n_samples - 1)

    def section_durations(self) -> np.ndarray:
        """Seconds of every section. Shape: (n_sections,)."""
        return np.diff(self.t[list(self.section_bounds())])

    def boundary_fractions(self) -> tuple[tuple[float, float], ...]:
        """(time, path length) fractions of every section boundary: the start (0, 0), each
        cut's, the end (1, 1). Length n_sections + 1."""
        inner = tuple((c.time_fraction, c.arc_fraction) for c in self.cuts)
        return ((0.0, 0.0), *inner, (1.0, 1.0))

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (plain lists and floats; round-trips exactly through json)."""
        return {
            "format": TRAJECTORY_FORMAT,
            "frame": "base",
            "joints": list(RIGHT_ARM_JOINTS),
            "t": self.t.tolist(),
            "p_base_gripper": self.p_base_gripper.tolist(),
            "q": self.q.tolist(),
            "cuts": [c.to_dict() for c in self.cuts],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Trajectory:
        """Inverse of ``to_dict``; ValueError on a malformed or foreign document."""
        if not isinstance(data, dict):
            raise ValueError("a stored trajectory must be a dict")
        required = {"format", "frame", "joints", "t", "p_base_gripper", "q", "cuts"}
        missing = sorted(required - data.keys())
        if missing:
            raise ValueError(f"stored trajectory lacks keys {missing}")
        if data["format"] != TRAJECTORY_FORMAT:
            raise ValueError(f"unknown trajectory format {data['format']!r}")
        if data["frame"] != "base":
            raise ValueError(f"stored trajectory must be in the base frame, got {data['frame']!r}")
        if list(data["joints"]) != list(RIGHT_ARM_JOINTS):
            raise ValueError(f"stored joints {data['joints']} differ from {RIGHT_ARM_JOINTS}")
        if not isinstance(data["cuts"], list):
            raise ValueError("cuts must be a list")
        cut_keys = {"index", "time", "time_fraction", "arc_fraction"}
        cuts = []
        for i, c in enumerate(data["cuts"]):
            if not isinstance(c, dict) or set(c) != cut_keys:
                raise ValueError(f"cuts[{i}] must be a dict with keys {sorted(cut_keys)}")
            cuts.append(SectionCut(**c))
        return cls(
            t=data["t"], p_base_gripper=data["p_base_gripper"], q=data["q"], cuts=tuple(cuts)
        )


def min_jerk(tau: np.ndarray) -> np.ndarray:
    """Minimum-jerk progress 10 tau^3 - 15 tau^4 + 6 tau^5 for tau in [0, 1].  Shape kept."""
    tau = np.asarray(tau, dtype=float)
    return tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))


def _positive(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return float(value)


def _check_path(path: Any) -> np.ndarray:
    path = np.asarray(path, dtype=float)
    if path.ndim != 2 or path.shape[1] != 3:
        raise ValueError(f"path must have shape (N, 3), got {path.shape}")
    if len(path) < 2:
        raise ValueError(f"path needs at least 2 waypoints, got {len(path)}")
    if not np.all(np.isfinite(path)):
        raise ValueError("path must be finite")
    return path


def _check_choice(value: Any, name: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(choices)}; got {value!r}")


def _check_timing(
    path: np.ndarray,
    n_sections: Any,
    rate_hz: Any,
    peak_speed: Any,
    section_cut: Any = DEFAULT_SECTION_CUT,
    section_timing: Any = DEFAULT_SECTION_TIMING,
) -> None:
    if isinstance(n_sections, bool) or not isinstance(n_sections, int | np.integer):
        raise ValueError(f"n_sections must be an integer, got {n_sections!r}")
    if n_sections < 1:
        raise ValueError(f"n_sections must be at least 1, got {n_sections}")
    if len(path) - 1 < n_sections:
        raise ValueError(
            f"{n_sections} sections need at least {n_sections + 1} waypoints, got {len(path)}"
        )
    _check_choice(section_cut, "section_cut", SECTION_CUTS)
    _check_choice(section_timing, "section_timing", SECTION_TIMINGS)
    if section_cut == "waypoints" and n_sections > 1 and len(path) < 2 * n_sections:
        raise ValueError(
            f'section_cut "waypoints" needs at least {2 * n_sections} waypoints for '
            f"{n_sections} sections (the first section ends on waypoint floor(N / {n_sections}) "
            f"- 1, which must not be the start), got {len(path)}"
        )
    _positive(rate_hz, "rate_hz")
    _positive(peak_speed, "peak_speed")
    if not np.any(np.diff(path, axis=0)):
        raise ValueError("path has zero length (all waypoints coincide)")


def cut_arc_lengths(
    s_waypoints: np.ndarray, *, n_sections: int, section_cut: str = DEFAULT_SECTION_CUT
) -> np.ndarray:
    """Arc length of each inner cut (see the module docstring for the rules).

    Shape: s_waypoints (N,) the arc length of every waypoint, increasing -> (n_sections - 1,).
    """
    s_waypoints = np.asarray(s_waypoints, dtype=float)
    _check_choice(section_cut, "section_cut", SECTION_CUTS)
    n = len(s_waypoints)
    length = float(s_waypoints[-1])
    k = np.arange(1, n_sections)
    if section_cut == "waypoints":
        return s_waypoints[(k * n) // n_sections - 1]
    if section_cut == "time":
        return length * min_jerk(k / n_sections)
    return length * k / n_sections


def _timed(length: float, *, rate_hz: float, peak_speed: float) -> tuple[np.ndarray, np.ndarray]:
    """Times and arc lengths of one minimum-jerk motion over ``length`` from rest to rest.

    Shape: -> (t (S,), s (S,)), t from 0 to its duration, samples 1 / rate_hz apart plus one
    exactly at the end.
    """
    duration = MIN_JERK_PEAK_RATIO * length / peak_speed
    t = np.arange(math.ceil(duration * rate_hz)) / rate_hz
    t = np.append(t[t < duration - TIME_TOLERANCE], duration)
    s = length * min_jerk(t / duration)
    s[-1] = length
    return t, s


def sample_path(
    path: np.ndarray,
    *,
    n_sections: int = DEFAULT_N_SECTIONS,
    rate_hz: float = DEFAULT_RATE_HZ,
    peak_speed: float = DEFAULT_PEAK_SPEED,
    section_cut: str = DEFAULT_SECTION_CUT,
    section_timing: str = DEFAULT_SECTION_TIMING,
) -> tuple[np.ndarray, np.ndarray, tuple[SectionCut, ...]]:
    """Timing and section cuts of a Cartesian path, without IK (pure; see module docstring).

    Shape: path (N, 3) -> (t (T,), p (T, 3), cuts: n_sections - 1 SectionCut).
    """
    path = _check_path(path)
    _check_timing(path, n_sections, rate_hz, peak_speed, section_cut, section_timing)
    rate_hz, peak_speed = float(rate_hz), float(peak_speed)
    curve, s_way = _curve(path)
    length = float(s_way[-1])
    s_cuts = cut_arc_lengths(s_way, n_sections=n_sections, section_cut=section_cut)
    bounds_s = np.concatenate([[0.0], s_cuts, [length]])
    if np.any(np.diff(bounds_s) <= 0):
        raise ValueError(
            f"the cuts at arc lengths {np.round(s_cuts, 4).tolist()} m of {length:.4f} m leave "
            "an empty section: a section of the path has no length (repeated waypoints)"
        )

    if section_timing == "rest_to_rest":
        t_parts, s_parts, indices = [np.zeros(1)], [np.zeros(1)], []
        for a, b in zip(bounds_s[:-1], bounds_s[1:], strict=True):
            t_k, s_k = _timed(b - a, rate_hz=rate_hz, peak_speed=peak_speed)
            t_parts.append(t_parts[-1][-1] + t_k[1:])
            s_parts.append(a + s_k[1:])
            indices.append(sum(len(part) for part in t_parts) - 1)
        t, s = np.concatenate(t_parts), np.concatenate(s_parts)
        s[indices] = bounds_s[1:]  # exactly on the cut, whatever the round-off of the sums
        indices = indices[:-1]
    else:
        t, s = _timed(length, rate_hz=rate_hz, peak_speed=peak_speed)
        indices = [int(np.argmin(np.abs(s - cut))) for cut in s_cuts]
    p = curve(s)
    p[0], p[-1] = path[0], path[-1]

    duration = float(t[-1])
    cuts = tuple(
        SectionCut(
            index=index,
            time=float(t[index]),
            time_fraction=float(t[index] / duration),
            arc_fraction=float(s[index] / length),
        )
        for index in indices
    )
    bounds = [0, *indices, len(t) - 1]
    if any(b <= a for a, b in zip(bounds, bounds[1:], strict=False)):
        raise ValueError(
            f"cut samples {bounds[1:-1]} of {len(t)} leave an empty section: too few samples "
            f"for {n_sections} sections (raise rate_hz or lower peak_speed)"
        )
    return t, p, cuts


def _curve(path: np.ndarray) -> tuple[Any, np.ndarray]:
    """(position at arc length s, arc length of every waypoint) of the curve through `path`.

    Shape: path (N, 3) -> (callable (S,) -> (S, 3), (N,)).
    """
    segment = np.linalg.norm(np.diff(path, axis=0), axis=1)
    u_way = np.concatenate([[0.0], np.cumsum(segment)])
    keep = np.concatenate([[True], segment > 0])  # repeated waypoints add no parameter range
    u_kept, p_kept = u_way[keep], path[keep]
    if len(u_kept) < 3:  # one segment: the straight line itself

        def line(s: np.ndarray) -> np.ndarray:
            return np.column_stack([np.interp(s, u_kept, p_kept[:, i]) for i in range(3)])

        return line, u_way
    spline_xy = CubicSpline(u_kept, p_kept[:, :2], bc_type="natural")
    spline_z = PchipInterpolator(u_kept, p_kept[:, 2])

    def spline(u: np.ndarray) -> np.ndarray:
        return np.column_stack([spline_xy(u), spline_z(u)])

    u_dense = np.concatenate(
        [
            np.linspace(a, b, ARC_SAMPLES_PER_SEGMENT, endpoint=False)
            for a, b in zip(u_kept[:-1], u_kept[1:], strict=True)
        ]
        + [u_kept[-1:]]
    )
    s_dense = np.concatenate(
        [[0.0], np.cumsum(np.linalg.norm(np.diff(spline(u_dense), axis=0), axis=1))]
    )
    s_way = np.interp(u_way, u_dense, s_dense)

    def position(s: np.ndarray) -> np.ndarray:
        return spline(np.interp(s, s_dense, u_dense))

    return position, s_way


def build_trajectory(
    path: np.ndarray,
    *,
    baxter: Baxter,
    q_start: np.ndarray,
    R_base_gripper: np.ndarray,
    n_sections: int = DEFAULT_N_SECTIONS,
    rate_hz: float = DEFAULT_RATE_HZ,
    peak_speed: float = DEFAULT_PEAK_SPEED,
    section_cut: str = DEFAULT_SECTION_CUT,
    section_timing: str = DEFAULT_SECTION_TIMING,
) -> Trajectory:
    """Time a Cartesian gripper path, solve IK per sample, and cut it into sections.

    Shape: path (N, 3) base-frame waypoints, q_start (7,) the arm's configuration when the
    motion starts, R_base_gripper (3, 3) the fixed gripper orientation.
    Raises ValueError on bad input, IKError when the arm cannot follow the path without a jump.
    """
    path = _check_path(path)
    if not isinstance(baxter, Baxter):
        raise ValueError(f"baxter must be a Baxter (load_baxter()), got {type(baxter).__name__}")
    q_start = np.asarray(q_start, dtype=float)
    if q_start.shape != (7,):
        raise ValueError(f"q_start must have shape (7,), got {q_start.shape}")
    if not np.all(np.isfinite(q_start)):
        raise ValueError("q_start must be finite")
    R = np.asarray(R_base_gripper, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f"R_base_gripper must have shape (3, 3), got {R.shape}")
    if not np.all(np.isfinite(R)):
        raise ValueError("R_base_gripper must be finite")
    if np.abs(R.T @ R - np.eye(3)).max() > ROTATION_TOLERANCE or np.linalg.det(R) < 0:
        raise ValueError("R_base_gripper must be a rotation matrix (orthonormal, det +1)")
    _check_timing(path, n_sections, rate_hz, peak_speed, section_cut, section_timing)

    t, p, cuts = sample_path(
        path,
        n_sections=n_sections,
        rate_hz=rate_hz,
        peak_speed=peak_speed,
        section_cut=section_cut,
        section_timing=section_timing,
    )
    q = baxter.ik_path(p, R, q_start)
    return Trajectory(t=t, p_base_gripper=p, q=q, cuts=cuts)


__all__ = [
    "DEFAULT_N_SECTIONS",
    "DEFAULT_PEAK_SPEED",
    "DEFAULT_RATE_HZ",
    "DEFAULT_SECTION_CUT",
    "DEFAULT_SECTION_TIMING",
    "SECTION_CUTS",
    "SECTION_TIMINGS",
    "SectionCut",
    "Trajectory",
    "build_trajectory",
    "cut_arc_lengths",
    "min_jerk",
    "sample_path",
]
