"""Input checks shared by the planners: each problem its own ValueError naming the argument."""

from __future__ import annotations

from typing import Any

import numpy as np


def point3(value: Any, name: str) -> np.ndarray:
    """A finite 3-D point as a new float array. Shape: (3,)."""
    arr = np.array(value, dtype=float)
    if arr.shape != (3,):
        raise ValueError(f"{name} must have shape (3,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr
