"""Timed joint trajectories for the study: a Cartesian path, smooth timing, IK, section cuts.

``build_trajectory`` turns a Cartesian gripper path (waypoints in the base frame) into samples at
``rate_hz``: arc length follows a minimum-jerk profile s(tau) = L (10 tau^3 - 15 tau^4 + 6 tau^5),
whose peak speed is 1.875 L / D, so the duration D = 1.875 L / peak_speed makes the peak Cartesian
speed exactly ``peak_speed``.  Samples lie at i / rate_hz plus one final sample exactly at D.

Between waypoints the gripper follows a curve through every waypoint, parameterised by chord
length: x-y follow a natural cubic spline (tangents are continuous, so a planner's keyframe
polyline plays without corners), height follows a shape-preserving cubic (PCHIP), so a height
that only decreases along the waypoints (the potential field's) only decreases along the curve.
Both reproduce straight lines exactly.

The trajectory is split into ``n_sections`` sections as the published study code does: the cuts
sit at waypoint-index fractions k / n_sections of the Cartesian path (rounded to the nearest
waypoint).  Each cut is mapped to the sample nearest its arc-length position; the robot pauses on
that sample, so a cut's ``time``, ``time_fraction`` and ``arc_fraction`` are those of the sample
(within half a sample step of the waypoint's own arc-length fraction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.interpolate import CubicSpline, PchipInterpolator

from planners.baxter import RIGHT_ARM_JOINTS, Baxter

DEFAULT_N_SECTIONS = 3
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
        bounds = [0, *(c.index for c in self.cuts), self.n_samples - 1]
        return bounds[k - 1], bounds[k]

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


def _check_timing(path: np.ndarray, n_sections: Any, rate_hz: Any, peak_speed: Any) -> None:
    if isinstance(n_sections, bool) or not isinstance(n_sections, int | np.integer):
        raise ValueError(f"n_sections must be an integer, got {n_sections!r}")
    if n_sections < 1:
        raise ValueError(f"n_sections must be at least 1, got {n_sections}")
    if len(path) - 1 < n_sections:
        raise ValueError(
            f"{n_sections} sections need at least {n_sections + 1} waypoints, got {len(path)}"
        )
    _positive(rate_hz, "rate_hz")
    _positive(peak_speed, "peak_speed")
    if not np.any(np.diff(path, axis=0)):
        raise ValueError("path has zero length (all waypoints coincide)")


def sample_path(
    path: np.ndarray,
    *,
    n_sections: int = DEFAULT_N_SECTIONS,
    rate_hz: float = DEFAULT_RATE_HZ,
    peak_speed: float = DEFAULT_PEAK_SPEED,
) -> tuple[np.ndarray, np.ndarray, tuple[SectionCut, ...]]:
    """Timing and section cuts of a Cartesian path, without IK (pure; see module docstring).

    Shape: path (N, 3) -> (t (T,), p (T, 3), cuts: n_sections - 1 SectionCut).
    """
    path = _check_path(path)
    _check_timing(path, n_sections, rate_hz, peak_speed)
    curve, s_way = _curve(path)
    length = float(s_way[-1])

    # Minimum jerk in arc length; this duration makes the peak speed exactly peak_speed.
    duration = MIN_JERK_PEAK_RATIO * length / float(peak_speed)
    t = np.arange(math.ceil(duration * rate_hz)) / float(rate_hz)
    t = np.append(t[t < duration - TIME_TOLERANCE], duration)
    s = length * min_jerk(t / duration)
    s[-1] = length
    p = curve(s)
    p[0], p[-1] = path[0], path[-1]

    cuts = []
    for k in range(1, n_sections):
        waypoint = math.floor(k * (len(path) - 1) / n_sections + 0.5)
        index = int(np.argmin(np.abs(s - s_way[waypoint])))
        cuts.append(
            SectionCut(
                index=index,
                time=float(t[index]),
                time_fraction=float(t[index] / duration),
                arc_fraction=float(s[index] / length),
            )
        )
    bounds = [0, *(c.index for c in cuts), len(t) - 1]
    if any(b <= a for a, b in zip(bounds, bounds[1:], strict=False)):
        raise ValueError(
            f"cut samples {bounds[1:-1]} of {len(t)} leave an empty section: too few samples "
            f"for {n_sections} sections (raise rate_hz or lower peak_speed) or a section of "
            "the path has no length"
        )
    return t, p, tuple(cuts)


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
    _check_timing(path, n_sections, rate_hz, peak_speed)

    t, p, cuts = sample_path(path, n_sections=n_sections, rate_hz=rate_hz, peak_speed=peak_speed)
    q = baxter.ik_path(p, R, q_start)
    return Trajectory(t=t, p_base_gripper=p, q=q, cuts=cuts)


__all__ = [
    "DEFAULT_N_SECTIONS",
    "DEFAULT_PEAK_SPEED",
    "DEFAULT_RATE_HZ",
    "SectionCut",
    "Trajectory",
    "build_trajectory",
    "min_jerk",
    "sample_path",
]
