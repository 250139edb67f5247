"""Every label tile is visible and readable from every camera a shipped study shows a table
from: pure numpy, the pinhole projection viser draws with (app/viewer/projection.py).

For each study file (app/study/*.toml and the tests' study files) and each of its blocks with
a camera of its own ([blocks.viewer]), the block's layout seen from that camera; and every
shipped layout (planners/layouts/) from every such camera. (The tests' small studies without
block cameras show their tables from a distant [viewer] camera, which no shipped study uses.)
Each tile's 4 corners and each object's bounding box (8 corners) are projected into the view:
no object's outline on screen overlaps a tile that the object rises above (a tile on the table
lies under everything standing on it, so an overlap is an object hiding it; a lid lies above
every object), no lid overlaps a tile on the table, every tile lies inside the view and on the
table, clear of the other tiles, nearer on screen to its own object than to any other, and at
least MIN_LABEL_VIEW_HEIGHT of the view's height high.
"""

from __future__ import annotations

import numpy as np
import pytest

from app.study.definition_loader import load_definition
from app.viewer.camera import Camera
from app.viewer.labels import (
    LABEL_ASPECT,
    LABEL_LIFT,
    LABEL_VIEW_HEIGHT,
    MIN_LABEL_VIEW_HEIGHT,
    LabelSpot,
    convex_hull,
    label_spots,
    lid_z,
    object_box_corners,
    polygons_apart,
    table_top_z,
    tile_corners,
    view_axes,
    world_centre,
)
from app.viewer.projection import project
from planners import OBJECT_SIZE, TABLE, Layout, load_layout
from planners.layouts import available_layouts
from tests.support.paths import REPO_ROOT

ROOT = REPO_ROOT
STUDY_FILES = sorted(
    [*(ROOT / "app" / "study").glob("*.toml"), *(ROOT / "tests").rglob("*study*.toml")]
)
# The 3D pane of a 1400 x 850 window (the study page's panel takes 22rem); tile heights are
# shares of the view's height, so they hold for any window (the vertical field of view is fixed).
VIEW_PX = (1048, 850)


def shown_tables() -> list[tuple[str, str, Camera]]:
    """(study file, layout, camera) of every block with its own camera, of every study file."""
    tables = []
    for path in STUDY_FILES:
        definition = load_definition(path)
        for block in definition.blocks:
            if block.camera is not None:
                tables.append((path.name, block.layout, definition.camera_of(block.name)))
    return tables


def shipped_layouts() -> list[str]:
    return sorted(available_layouts())


def checked_views() -> list[tuple[str, str, Camera]]:
    """Every table a study shows, and every shipped layout from every camera of those."""
    views = {(layout, camera): where for where, layout, camera in shown_tables()}
    cameras = dict.fromkeys(camera for _where, _layout, camera in shown_tables())
    for layout in shipped_layouts():
        for camera in cameras:
            views.setdefault((layout, camera), "a study's camera")
    return [(where, layout, camera) for (layout, camera), where in views.items()]


def tile_problems(layout: Layout, camera: Camera) -> list[str]:
    """What is wrong with each tile of this layout seen from this camera (empty: nothing)."""
    position, look_at = camera.position, camera.look_at
    width, height = VIEW_PX
    spots = label_spots(layout, position, look_at)
    right, away = view_axes(position, look_at)
    centres = {o.id: world_centre(o.position) for o in layout.objects}

    def on_screen(points: np.ndarray) -> np.ndarray:
        return project(points, position, look_at, width, height)

    outlines = {i: convex_hull(on_screen(object_box_corners(c))) for i, c in centres.items()}
    feet = {i: on_screen(np.array([c[0], c[1], table_top_z()])) for i, c in centres.items()}
    tiles = {
        i: tile_corners(
            centres[i][:2] + spot.offset,
            spot.size,
            right,
            away,
            lid_z(centres[i]) if spot.on_top else table_top_z() + LABEL_LIFT,
        )
        for i, spot in spots.items()
    }
    quads = {i: on_screen(corners) for i, corners in tiles.items()}
    problems = []
    for obj in layout.objects:
        label, corners, quad = obj.label, tiles[obj.id], quads[obj.id]
        seen_height = np.ptp(quad[:, 1]) / height
        if seen_height < MIN_LABEL_VIEW_HEIGHT:
            problems.append(f"{label}: {seen_height * height:.1f} px high")
        if not ((quad >= 0).all() and (quad[:, 0] <= width).all() and (quad[:, 1] <= height).all()):
            problems.append(f"{label}: outside the view")
        x, y = corners[:, 0], corners[:, 1]
        if not (
            TABLE.x_min <= x.min() <= x.max() <= TABLE.x_max
            and TABLE.y_min <= y.min() <= y.max() <= TABLE.y_max
        ):
            problems.append(f"{label}: off the table")
        # The camera is above every tile: only what rises above a tile's plane can hide it, and
        # it does where their outlines on screen overlap. Tiles on the table lie under every
        # object; a lid lies above them all.
        assert position[2] > corners[:, 2].max()
        for other in layout.objects:
            top = centres[other.id][2] + OBJECT_SIZE / 2
            if top > corners[0, 2] and not polygons_apart(quad, outlines[other.id]):
                problems.append(f"{label}: hidden by {other.label}")
            if other.id != obj.id and spots[other.id].on_top and not spots[obj.id].on_top:
                if not polygons_apart(quad, quads[other.id]):
                    problems.append(f"{label}: hidden by the lid of {other.label}")
        if not spots[obj.id].on_top:
            middle = quad.mean(axis=0)
            own = np.linalg.norm(feet[obj.id] - middle)
            nearest = min(
                (float(np.linalg.norm(f - middle)), layout.by_id(i).label)
                for i, f in feet.items()
                if i != obj.id
            )
            if nearest[0] <= own:
                problems.append(f"{label}: nearer to {nearest[1]} on screen")
        for other in layout.objects:
            both_on_table = not (spots[obj.id].on_top or spots[other.id].on_top)
            if other.id != obj.id and both_on_table:
                if not polygons_apart(corners[:, :2], tiles[other.id][:, :2], 1e-9):
                    problems.append(f"{label}: overlaps the tile of {other.label}")
    return problems


@pytest.mark.parametrize(
    ("where", "layout_name", "camera"),
    checked_views(),
    ids=lambda value: value if isinstance(value, str) else "",
)
def test_every_tile_is_seen_whole_and_large_enough(
    where: str, layout_name: str, camera: Camera
) -> None:
    layout = load_layout(layout_name)
    assert not tile_problems(layout, camera), (where, layout_name, camera)


def test_the_checks_cover_every_study_and_layout() -> None:
    names = {path.name for path in STUDY_FILES}
    assert {"default.toml", "cluttered_study.toml", "small_study.toml"} <= names
    assert {"uncluttered-row", "cluttered-tools"} <= set(shipped_layouts())
    shown = {(where, layout) for where, layout, _camera in shown_tables()}
    for where in ("default.toml", "cluttered_study.toml"):
        assert {(where, "cluttered-tools"), (where, "uncluttered-row")} <= shown


def test_tiles_read_the_same_wherever_they_lie() -> None:
    """From the default study's cameras every tile on the table is about as high on screen as
    asked, at the back of the table as at its front, and as wide as its texture (the letter is
    not squashed)."""
    definition = load_definition()
    width, height = VIEW_PX
    for block in definition.blocks:
        layout = load_layout(block.layout)
        camera = definition.camera_of(block.name)
        position, look_at = camera.position, camera.look_at
        right, away = view_axes(position, look_at)
        spots: dict[int, LabelSpot] = label_spots(layout, position, look_at)
        on_table = {i: s for i, s in spots.items() if not s.on_top}
        heights = np.array([s.view_height for s in on_table.values()])
        assert heights.min() >= MIN_LABEL_VIEW_HEIGHT, block.name
        assert heights.max() <= LABEL_VIEW_HEIGHT * 1.2, block.name
        for i, spot in on_table.items():
            centre = world_centre(layout.by_id(i).position)[:2] + spot.offset
            corners = tile_corners(centre, spot.size, right, away, table_top_z())
            quad = project(corners, position, look_at, width, height)
            # corners: near left, near right, far right, far left
            across = (np.linalg.norm(quad[1] - quad[0]) + np.linalg.norm(quad[2] - quad[3])) / 2
            aspect = across / np.ptp(quad[:, 1])
            assert LABEL_ASPECT * 0.85 <= aspect <= LABEL_ASPECT * 1.25, (block.name, i, aspect)
        assert len(on_table) >= len(spots) - 2  # lids only where the table round is hidden


def test_a_hidden_tile_is_found() -> None:
    """The check itself: a tile put right behind an object (seen from its camera) is hidden."""
    layout = load_layout("uncluttered-row")
    camera = Camera((1.2, -0.45, 1.6), (0.4, -0.45, 1.1))
    position, look_at = camera.position, camera.look_at
    right, away = view_axes(position, look_at)
    obj = layout.objects[0]
    behind = world_centre(obj.position)[:2] + 0.04 * away
    quad = project(
        tile_corners(behind, (0.04, 0.02), right, away, table_top_z()), position, look_at, *VIEW_PX
    )
    outline = convex_hull(
        project(object_box_corners(world_centre(obj.position)), position, look_at, *VIEW_PX)
    )
    assert not polygons_apart(quad, outline)
