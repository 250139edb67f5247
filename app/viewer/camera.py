"""The 3D view's geometry words: a point or direction in space (``Vec3``) and a viewpoint
(``Camera``), the one camera type from the study definition to the browser."""

from __future__ import annotations

from dataclasses import dataclass

Vec3 = tuple[float, float, float]  # x, y, z in metres (a point) or a direction; frame by name


@dataclass(frozen=True)
class Camera:
    """A viewpoint in the world frame (floor z = 0): the eye at ``position`` looking at
    ``look_at``, image up +z. A block's camera, a viewer's, a logged pose and a replay's."""

    position: Vec3
    look_at: Vec3
