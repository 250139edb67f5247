"""Where world points land in the participant's 3D view: viser's pinhole camera, z up.

viser (three.js) draws with a 75 deg vertical field of view and the view's own aspect ratio; the
study checks its cameras with this projection (every object and gripper sample on screen, the
objects apart from each other), and the browser tests click objects where it puts them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

FOV_Y_DEG = 75.0  # viser's default vertical field of view
# The view the cameras are checked for: 16:10, about the 3D pane of a 1400 x 850 window.
REFERENCE_VIEW_PX = (1000, 625)


def project(
    points: np.ndarray,
    position: Sequence[float],
    look_at: Sequence[float],
    width: float,
    height: float,
    *,
    fov_y_deg: float = FOV_Y_DEG,
) -> np.ndarray:
    """Pixels (x right, y down) of world points; points behind the camera get NaN.

    Shape: (N, 3) -> (N, 2), or (3,) -> (2,).
    """
    pts = np.asarray(points, dtype=float)
    single = pts.ndim == 1
    pts = np.atleast_2d(pts)
    c, target = np.asarray(position, dtype=float), np.asarray(look_at, dtype=float)
    forward = (target - c) / np.linalg.norm(target - c)
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    d = pts - c
    depth = d @ forward
    tan_half = math.tan(math.radians(fov_y_deg) / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_ndc = (d @ right) / (depth * tan_half * width / height)
        y_ndc = (d @ up) / (depth * tan_half)
    pixels = np.column_stack([(x_ndc + 1) / 2 * width, (1 - y_ndc) / 2 * height])
    pixels[depth <= 0] = np.nan
    return pixels[0] if single else pixels


def pitch_down_deg(position: Sequence[float], look_at: Sequence[float]) -> float:
    """How far below the horizon the camera looks (degrees)."""
    view = np.subtract(look_at, position)
    return float(np.degrees(np.arctan2(-view[2], np.linalg.norm(view[:2]))))
