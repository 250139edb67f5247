"""Straight-line Cartesian paths (the baseline reach, and a test fixture for the timing code)."""

from __future__ import annotations

import numpy as np

from planners.checks import point3


def plan_straight_line(start: np.ndarray, target: np.ndarray, n: int) -> np.ndarray:
    """``n`` evenly spaced points from ``start`` to ``target``, both included.

    Shape: start (3,), target (3,) -> (n, 3).
    """
    start = point3(start, "start")
    target = point3(target, "target")
    if isinstance(n, bool) or not isinstance(n, int | np.integer):
        raise ValueError(f"n must be an integer, got {type(n).__name__}")
    if n < 2:
        raise ValueError(f"n must be at least 2 (start and target), got {n}")
    s = np.linspace(0.0, 1.0, int(n))[:, None]
    path = (1.0 - s) * start + s * target
    path[-1] = target  # exact end point, free of rounding
    return path
