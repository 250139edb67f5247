"""Where each object's label tile lies, and how large, for one camera.

A tile lies flat on the table beside its object: in front of it as the camera sees it where
there is room, else beside it, else behind it. It is sized for the camera: every tile is
LABEL_VIEW_HEIGHT of the view's height on screen, and LABEL_ASPECT times as wide, so a tile at
the back of the table is larger on the table than one at the front and both read the same. A
spot is free when, seen from the camera, no object covers any part of the tile (its projected
corners against every object's projected box, app/viewer/projection.py), the tile lies on the
table and inside the view, clear of every other tile, and no other object is nearer to it on
screen than its own (a tile must not look like a neighbour's). Where no spot is free at that
size, the tile shrinks in steps down to MIN_LABEL_VIEW_HEIGHT. An object with no free spot even
then (in the cluttered layout, one hemmed in by its neighbours and their shadows) wears its
label as a lid on its top instead: a square on a block, a disc on a can, as large as the
object (up to LID_MAX_SIZE where its top is too small to read). No object can hide a lid, since
none stands taller than another and the camera looks down on them all.

tests/app/viewer/test_labels.py checks every shipped layout from every block camera of the shipped
studies. Pure numpy: the scene (app/viewer/scene.py) adds the tiles.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from app.viewer.camera import Vec3
from app.viewer.projection import project
from planners import BASE_HEIGHT_IN_WORLD, OBJECT_SIZE, TABLE, Layout

# Every tile's height on screen, as a share of the view's height (viser's vertical field of
# view is fixed, so the share holds for any window): 0.028 is 24 px of the 850 px-high 3D pane
# of a 1400 x 850 window, the letter on it about 17 px.
LABEL_VIEW_HEIGHT = 0.028
# The readable minimum: no tile is lower on screen than this share of the view's height (20 px
# of an 850 px-high view, the letter on it about 14 px); tests/app/viewer/test_labels.py holds every
# block camera of the shipped studies to it.
MIN_LABEL_VIEW_HEIGHT = 0.024
LABEL_SHRINK_STEPS = 4  # heights tried from the first down to the minimum
LABEL_ASPECT = 1.5  # a table tile's width over its height, on screen and in its texture
LABEL_GAP = 0.006  # metres between a tile and its own object, and between tiles
LABEL_LIFT = 0.001  # metres above the table top (or a lid above its object), not lost in it
LID_MAX_SIZE = 1.3 * OBJECT_SIZE  # a lid is as large as its object's top, up to this
# Pixels of an 850 px-high view by which an object's outline on screen must miss a tile.
OCCLUSION_MARGIN_PX = 2.0
# A tile is its own object's when that object's foot is nearer to it on screen than this share
# of any other object's.
OWN_OBJECT_NEARER = 0.8
# The view the placement is computed in (the 3D pane of a 1400 x 850 window); shares of its
# height hold for any view, since viser's vertical field of view is fixed.
PLACEMENT_VIEW_PX = (1048, 850)
# Candidate spots go out from the object in these steps of the tile's own size.
_STEPS = (0.0, 0.25, 0.5, 1.0)

Size = tuple[float, float]


@dataclass(frozen=True)
class LabelSpot:
    """A tile: its centre's offset from its object's centre (x, y, metres, world axes), its size
    (width along the view's horizontal, depth away from the camera, metres), its height on
    screen as a share of the view's height, and whether it is a lid on the object's top rather
    than a tile on the table."""

    offset: tuple[float, float]
    size: Size
    view_height: float
    on_top: bool = False


def table_top_z() -> float:
    """World height of the table top (metres)."""
    return BASE_HEIGHT_IN_WORLD + TABLE.top_z


def view_axes(position: Sequence[float], look_at: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """(right, away) on the table as this camera sees it: unit vectors in the xy plane."""
    forward = np.subtract(look_at, position)[:2].astype(float)
    if np.linalg.norm(forward) < 1e-9:  # looking straight down: the robot is "away"
        forward = np.array([-1.0, 0.0])
    away = forward / np.linalg.norm(forward)
    right = np.array([away[1], -away[0]])
    return right, away


def tile_corners(
    centre_xy: np.ndarray, size: Sequence[float], right: np.ndarray, away: np.ndarray, z: float
) -> np.ndarray:
    """The 4 world corners of a flat tile (counter-clockwise seen from above). Shape: (4, 3)."""
    width, depth = size
    corners = [
        centre_xy + su * width / 2 * right + sv * depth / 2 * away
        for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1))
    ]
    return np.array([[x, y, z] for x, y in corners])


def object_box_corners(centre: np.ndarray) -> np.ndarray:
    """The 8 corners of an object's bounding box (world, cubes and cans alike). Shape: (8, 3)."""
    h = OBJECT_SIZE / 2
    return np.asarray(centre, dtype=float) + np.array(list(itertools.product((-h, h), repeat=3)))


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise hull of 2D points (Andrew's monotone chain). Shape: (N, 2) -> (H, 2)."""
    pts = sorted({(float(x), float(y)) for x, y in points})
    if len(pts) <= 2:
        return np.array(pts)

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2:
                (ax, ay), (bx, by) = out[-2], out[-1]
                if (bx - ax) * (p[1] - ay) - (by - ay) * (p[0] - ax) > 0:
                    break
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def edge_normals(polygon: np.ndarray) -> np.ndarray:
    """Unit normals of a convex polygon's edges (vertices in order). Shape: (N, 2) -> (E, 2)."""
    edges = np.concatenate([polygon[1:], polygon[:1]]) - polygon
    normals = np.column_stack([edges[:, 1], -edges[:, 0]])
    lengths = np.linalg.norm(normals, axis=1)
    keep = lengths > 1e-12
    return normals[keep] / lengths[keep, None]


def polygons_apart(a: np.ndarray, b: np.ndarray, margin: float = 0.0) -> bool:
    """True if two convex polygons (vertices in order) are at least `margin` apart along some
    edge normal of either (the separating axis test). Shape: (N, 2), (M, 2)."""
    normals = np.concatenate([edge_normals(a), edge_normals(b)])
    pa, pb = a @ normals.T, b @ normals.T
    gaps = np.maximum(pb.min(axis=0) - pa.max(axis=0), pa.min(axis=0) - pb.max(axis=0))
    return bool((gaps >= margin).any())


def screen_height(pixels: np.ndarray, view_height: float) -> float:
    """A projected shape's height as a share of the view's height. Shape: (N, 2)."""
    return float(np.ptp(pixels[:, 1]) / view_height)


def label_spots(layout: Layout, position: Vec3, look_at: Vec3) -> dict[int, LabelSpot]:
    """Each object's tile for this camera (computed once per layout and camera)."""
    key = (tuple(float(v) for v in position), tuple(float(v) for v in look_at))
    return dict(_label_spots(layout, *key))


@lru_cache(maxsize=64)
def _label_spots(
    layout: Layout, position: Vec3, look_at: Vec3
) -> tuple[tuple[int, LabelSpot], ...]:
    return tuple(sorted(_Placer(layout, position, look_at).place().items()))


def world_centre(p_base: np.ndarray) -> np.ndarray:
    """An object's centre in the world frame (the base frame lifted). Shape: (3,)."""
    return np.asarray(p_base, dtype=float) + np.array([0.0, 0.0, BASE_HEIGHT_IN_WORLD])


def lid_z(centre: np.ndarray) -> float:
    """World height of a lid on the object centred here."""
    return float(centre[2]) + OBJECT_SIZE / 2 + LABEL_LIFT


class _Placer:
    """One layout's tiles for one camera, worked out in PLACEMENT_VIEW_PX pixels."""

    def __init__(self, layout: Layout, position: Vec3, look_at: Vec3) -> None:
        self.position, self.look_at = position, look_at
        self.width_px, self.height_px = PLACEMENT_VIEW_PX
        self.right, self.away = view_axes(position, look_at)
        self.z = table_top_z() + LABEL_LIFT
        self.ids = [o.id for o in layout.objects]
        self.centres = {o.id: world_centre(o.position) for o in layout.objects}
        self.obstacles = [
            convex_hull(self.project(object_box_corners(self.centres[i]))) for i in self.ids
        ]
        feet = np.array([[*self.centres[i][:2], table_top_z()] for i in self.ids])
        self.feet = self.project(feet)
        self.margin = OCCLUSION_MARGIN_PX * self.height_px / 850.0
        self.placed: list[tuple[np.ndarray, Size]] = []  # table tiles: (u, v) centre, size
        self._free: dict[tuple[int, float], list[tuple[np.ndarray, Size, np.ndarray]]] = {}

    def project(self, points: np.ndarray) -> np.ndarray:
        return project(points, self.position, self.look_at, self.width_px, self.height_px)

    def sizes_at(self, xy: np.ndarray, share: float) -> np.ndarray:
        """(width, depth) on the table of tiles centred at these points that are `share` of the
        view's height high on screen and LABEL_ASPECT times as wide (from a short flat cross at
        each point, projected). Shape: (K, 2) -> (K, 2)."""
        step = 0.005
        offsets = np.array([-self.away, self.away, -self.right, self.right]) * step
        ends = xy[:, None, :] + offsets[None, :, :]  # (K, 4, 2)
        flat = np.concatenate([ends, np.full((*ends.shape[:2], 1), self.z)], axis=2)
        px = self.project(flat.reshape(-1, 3)).reshape(-1, 4, 2)
        per_depth = np.abs(px[:, 1, 1] - px[:, 0, 1]) / (2 * step) / self.height_px
        per_width = np.abs(px[:, 3, 0] - px[:, 2, 0]) / (2 * step) / self.height_px
        return np.column_stack([LABEL_ASPECT * share / per_width, share / per_depth])

    def candidates(self, obj_id: int, share: float) -> list[tuple[np.ndarray, Size]]:
        """Tiles (centre xy, size) round the object, in the order they are tried: in front
        (then further out, then shifted sideways), beside it, behind it. Each is sized where it
        lies (sized at the object's foot, placed, then sized again there)."""
        xy = self.centres[obj_id][:2]
        shifts = (0.0, 0.5, -0.5, 1.0, -1.0)
        # (side clearances, depth clearances, widths out, depths out) of each spot's offset.
        recipes = [(shift, -1.0, 0.0, -step) for shift in shifts for step in _STEPS]
        recipes += [(sign, 0.0, sign * step, 0.0) for step in _STEPS for sign in (1.0, -1.0)]
        recipes += [(shift, 1.0, 0.0, step) for step in _STEPS for shift in shifts[:3]]
        plan = np.array(recipes)

        def placed(sizes: np.ndarray) -> np.ndarray:
            side = OBJECT_SIZE / 2 + LABEL_GAP + sizes[:, 0] / 2
            front = OBJECT_SIZE / 2 + LABEL_GAP + sizes[:, 1] / 2
            du = plan[:, 0] * side + plan[:, 2] * sizes[:, 0]
            dv = plan[:, 1] * front + plan[:, 3] * sizes[:, 1]
            return xy + du[:, None] * self.right + dv[:, None] * self.away

        first = np.repeat(self.sizes_at(xy[None, :], share), len(plan), axis=0)
        sizes = self.sizes_at(placed(first), share)
        centres = placed(sizes)
        return [(c, (float(w), float(d))) for c, (w, d) in zip(centres, sizes, strict=True)]

    def quads(self, centres: Sequence[np.ndarray], size: Size, z: float) -> np.ndarray:
        """Screen corners of tiles of this size at these centres. Shape: (K, 4, 2)."""
        corners = np.array([tile_corners(c, size, self.right, self.away, z) for c in centres])
        return self.project(corners.reshape(-1, 3)).reshape(len(centres), 4, 2)

    def seen(self, obj_id: int, centre: np.ndarray, size: Size, quad: np.ndarray) -> bool:
        """Whether a table tile there (`quad` on screen) lies on the table and inside the view,
        no object or lid hides it, and it reads as its object's (other tiles not looked at)."""
        corners = tile_corners(centre, size, self.right, self.away, self.z)
        x, y = corners[:, 0], corners[:, 1]
        if not (TABLE.x_min <= x.min() and x.max() <= TABLE.x_max):
            return False
        if not (TABLE.y_min <= y.min() and y.max() <= TABLE.y_max):
            return False
        if np.isnan(quad).any():
            return False
        low, high = quad.min(axis=0), quad.max(axis=0)
        if (low < 0).any() or high[0] > self.width_px or high[1] > self.height_px:
            return False
        if not all(self._apart(quad, low, high, outline) for outline in self.obstacles):
            return False
        distances = np.linalg.norm(self.feet - quad.mean(axis=0), axis=1)
        own = self.ids.index(obj_id)
        others = np.delete(distances, own)
        return not (len(others) and distances[own] >= OWN_OBJECT_NEARER * others.min())

    def _apart(
        self, quad: np.ndarray, low: np.ndarray, high: np.ndarray, outline: np.ndarray
    ) -> bool:
        if (outline.min(axis=0) - self.margin > high).any():
            return True
        if (outline.max(axis=0) + self.margin < low).any():
            return True
        return polygons_apart(quad, outline, self.margin)

    def free(self, obj_id: int, share: float) -> list[tuple[np.ndarray, Size, np.ndarray]]:
        """The candidate tiles (centre, size, screen corners) of this height that no object
        hides, in order (computed once per object and height)."""
        key = (obj_id, share)
        if key not in self._free:
            found = []
            for centre, size in self.candidates(obj_id, share):
                quad = self.quads([centre], size, self.z)[0]
                if self.seen(obj_id, centre, size, quad):
                    found.append((centre, size, quad))
            self._free[key] = found
        return self._free[key]

    def clear_of_tiles(self, centre: np.ndarray, size: Size) -> bool:
        uv = np.array([centre @ self.right, centre @ self.away])
        for other, (width, depth) in self.placed:
            du, dv = np.abs(other - uv)
            if du < (width + size[0]) / 2 + LABEL_GAP and dv < (depth + size[1]) / 2 + LABEL_GAP:
                return False
        return True

    def lid(self, obj_id: int) -> tuple[LabelSpot, np.ndarray]:
        """A lid on the object's top, and its outline on screen."""
        centre = self.centres[obj_id]
        needed = float(self.sizes_at(centre[None, :2], LABEL_VIEW_HEIGHT)[0, 1])
        side = float(np.clip(needed, OBJECT_SIZE, LID_MAX_SIZE))
        quad = self.quads([centre[:2]], (side, side), lid_z(centre))[0]
        spot = LabelSpot((0.0, 0.0), (side, side), screen_height(quad, self.height_px), True)
        return spot, quad

    def place(self) -> dict[int, LabelSpot]:
        shares = [
            float(s)
            for s in np.linspace(LABEL_VIEW_HEIGHT, MIN_LABEL_VIEW_HEIGHT, LABEL_SHRINK_STEPS + 1)
        ]
        spots: dict[int, LabelSpot] = {}
        # Lids first, for the objects no table tile round them would be seen at all; their
        # outlines (a lid may be larger than its object) then keep table tiles away.
        for obj_id in self.ids:
            if not self.free(obj_id, shares[-1]):
                spots[obj_id], quad = self.lid(obj_id)
                self.obstacles.append(convex_hull(quad))
        if any(spot.on_top for spot in spots.values()):
            self._free.clear()
        # The most crowded objects choose first: those with the fewest free spots at full size.
        rest = [i for i in self.ids if i not in spots]
        for obj_id in sorted(rest, key=lambda i: (len(self.free(i, LABEL_VIEW_HEIGHT)), i)):
            chosen = self.choose(obj_id, shares)
            if chosen is None:  # the neighbours' tiles took every spot: a lid after all
                spots[obj_id], _quad = self.lid(obj_id)
                continue
            centre, size, quad = chosen
            self.placed.append((np.array([centre @ self.right, centre @ self.away]), size))
            offset = centre - self.centres[obj_id][:2]
            spots[obj_id] = LabelSpot(
                offset=(float(offset[0]), float(offset[1])),
                size=(float(size[0]), float(size[1])),
                view_height=screen_height(quad, self.height_px),
            )
        return spots

    def choose(
        self, obj_id: int, shares: list[float]
    ) -> tuple[np.ndarray, Size, np.ndarray] | None:
        """The first free spot clear of the tiles placed, at the largest height that has one."""
        for share in shares:
            for centre, size, quad in self.free(obj_id, share):
                if self.clear_of_tiles(centre, size):
                    return centre, size, quad
        return None
