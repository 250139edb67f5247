"""The 3D view's geometry words: a point or direction in space (``Vec3``)."""

from __future__ import annotations

Vec3 = tuple[float, float, float]  # x, y, z in metres (a point) or a direction; frame by name
