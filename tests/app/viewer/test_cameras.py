"""The default study's cameras: each block's camera frames its table, looks down enough that depth
reads, keeps every object on screen and the whole robot a participant watches: the robot's head
and the moving arm, from shoulder to gripper, at every sample of every motion. It shows the
objects apart from each other. Pinhole projection as viser draws it (75 deg vertical field of
view) in a 16:10 view and in a narrower one (the browser tests' 3D pane); no browser needed.
The labels on the table are checked from the same cameras in tests/app/viewer/test_labels.py.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import astuple
from typing import Any

import numpy as np
from fastapi.testclient import TestClient

from app.core.config import Settings
from app.main import create_app
from app.study.definition_loader import load_definition
from app.study.runtime import StudyRuntime
from app.viewer.projection import REFERENCE_VIEW_PX, pitch_down_deg, project
from app.viewer.scene import world_from_base
from app.viewer.server import configure_lighting
from planners import BASE_HEIGHT_IN_WORLD, OBJECT_SIZE, Q_HOME_RIGHT, load_baxter
from planners.baxter import ARM_FRAMES, HEAD_FRAME, HEAD_HALF_EXTENT
from tests.support.paths import CLUTTERED_STUDY

WIDTH, HEIGHT = REFERENCE_VIEW_PX
VIEWS = (REFERENCE_VIEW_PX, (WIDTH, round(WIDTH / 1.2)))  # 16:10, and 1.2:1 (1048 x 850 px)
SCREEN_MARGIN_PX = 25  # everything stays this far inside the view's edges
MIN_OBJECT_SEPARATION_PX = 25  # centres of two objects at least this far apart on screen
# Looking down at least this far, so the table's depth reads; at most so far that the robot's
# head stays in view above the table.
PITCH_DOWN_DEG = (25.0, 50.0)
# The objects of a block span at least this share of the 16:10 view's width (the robot, its
# head and arm in view, takes the upper part of it).
MIN_WIDTH_FILLED = 0.33


def object_corners(centres: np.ndarray) -> np.ndarray:
    """The 8 corners of each object's bounding cube. Shape: (N, 3) -> (8 N, 3)."""
    h = OBJECT_SIZE / 2
    offsets = np.array(list(itertools.product((-h, h), repeat=3)))
    return (centres[:, None, :] + offsets[None, :, :]).reshape(-1, 3)


def block_names(runtime: StudyRuntime) -> list[str]:
    return [block.name for block in runtime.definition.blocks]


def _inside_every_view(
    name: str, points: np.ndarray, position: Any, look_at: Any, what: str
) -> None:
    """Every point projects at least SCREEN_MARGIN_PX inside each of VIEWS. Shape: (N, 3)."""
    for width, height in VIEWS:
        pixels = project(points, position, look_at, width, height)
        assert not np.isnan(pixels).any(), f"{name}: a point behind the camera"
        x, y = pixels[:, 0], pixels[:, 1]
        margin = min(x.min(), width - x.max(), y.min(), height - y.max())
        assert margin >= SCREEN_MARGIN_PX, (
            f"{name}: {what} only {margin:.0f} px inside a {width} x {height} view"
        )


def test_every_block_has_its_own_camera_looking_down(runtime: StudyRuntime) -> None:
    for block in runtime.definition.blocks:
        assert block.camera is not None, block.name
        position, look_at = astuple(runtime.definition.camera_of(block.name))
        low, high = PITCH_DOWN_DEG
        assert low <= pitch_down_deg(position, look_at) <= high, block.name


def head_corners() -> np.ndarray:
    """The 8 corners of a box round the head's screen, world frame. Shape: (8, 3)."""
    screen = load_baxter().frame_positions(Q_HOME_RIGHT[None, :], [HEAD_FRAME])[0, 0]
    offsets = np.array(list(itertools.product(*((-h, h) for h in HEAD_HALF_EXTENT))))
    return world_from_base(screen) + offsets


def test_the_whole_arm_and_the_head_stay_in_view_in_every_motion(runtime: StudyRuntime) -> None:
    """Shoulder, elbow, wrist and gripper (every joint frame of the arm) at every sample of
    every motion, and the head's screen, inside every block's view."""
    baxter = load_baxter()
    head = head_corners()
    checked = 0
    for name in block_names(runtime):
        position, look_at = astuple(runtime.definition.camera_of(name))
        points = [head]
        for (block, _target, _planner), motion in runtime.motions.items():
            if block == name:
                frames = baxter.frame_positions(motion.trajectory.q, ARM_FRAMES)
                points.append(frames.reshape(-1, 3) + (0.0, 0.0, BASE_HEIGHT_IN_WORLD))
                checked += 1
        _inside_every_view(name, np.concatenate(points), position, look_at, "the robot")
    assert checked == len(runtime.motions)


def test_objects_and_the_gripper_stay_on_screen_in_every_motion(runtime: StudyRuntime) -> None:
    checked = 0
    for name in block_names(runtime):
        position, look_at = astuple(runtime.definition.camera_of(name))
        layout = runtime.layouts[name]
        centres = np.array([world_from_base(obj.position) for obj in layout.objects])
        points = [object_corners(centres)]
        for (block, _target, _planner), motion in runtime.motions.items():
            if block == name:
                gripper = motion.trajectory.p_base_gripper + (0.0, 0.0, BASE_HEIGHT_IN_WORLD)
                points.append(gripper)
                checked += 1
        _inside_every_view(name, np.concatenate(points), position, look_at, "the table")
    assert checked == len(runtime.motions)


def test_objects_are_apart_on_screen_and_fill_the_view(runtime: StudyRuntime) -> None:
    for name in block_names(runtime):
        position, look_at = astuple(runtime.definition.camera_of(name))
        layout = runtime.layouts[name]
        centres = np.array([world_from_base(obj.position) for obj in layout.objects])
        pixels = project(centres, position, look_at, WIDTH, HEIGHT)
        gaps = np.linalg.norm(pixels[:, None, :] - pixels[None, :, :], axis=-1)
        gaps[np.diag_indices(len(gaps))] = np.inf
        i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
        assert gaps[i, j] >= MIN_OBJECT_SEPARATION_PX, (
            f"{name}: {layout.objects[i].label} and {layout.objects[j].label} are "
            f"{gaps[i, j]:.0f} px apart"
        )
        span = np.ptp(project(object_corners(centres), position, look_at, WIDTH, HEIGHT)[:, 0])
        assert span >= MIN_WIDTH_FILLED * WIDTH, f"{name}: objects span {span / WIDTH:.0%}"


def test_the_browser_tests_study_uses_the_default_cameras() -> None:
    default, cluttered = load_definition(), load_definition(CLUTTERED_STUDY)
    for block in cluttered.blocks:
        assert cluttered.camera_of(block.name) == default.camera_of(block.name)
    assert cluttered.practice is not None and cluttered.practice.block == "cluttered"


def test_a_participants_view_carries_the_camera_of_the_block_shown(settings: Settings) -> None:
    study = settings.model_copy(update={"definition": CLUTTERED_STUDY})
    definition = load_definition(CLUTTERED_STUDY)
    with TestClient(create_app(study)) as client:
        token = client.post("/api/participants", json={"url_params": {}}).json()["token"]
        snapshot = client.app.state.services.hub.snapshot(token)  # type: ignore[attr-defined]
        assert snapshot is not None
        view, _pose = snapshot
        assert view.camera == definition.camera_of("cluttered")  # the practice's block


def test_a_light_shines_on_the_arms_side_that_each_camera_sees(runtime: StudyRuntime) -> None:
    """Of the directional lights (three.js: shining from where they stand toward the world's
    origin), one falls on the face of the arm turned to each block camera: within 30 degrees of
    the direction from the elbow to the camera."""
    lights: list[tuple[str, dict[str, Any]]] = []

    class Scene:
        def __getattr__(self, name: str) -> Callable[..., None]:
            return lambda *args, **kwargs: lights.append((name, kwargs))

    configure_lighting(Scene())  # type: ignore[arg-type]
    directional = [
        np.asarray(kw["position"], float) for name, kw in lights if name == "add_light_directional"
    ]
    towards = np.array([d / np.linalg.norm(d) for d in directional])
    elbow = load_baxter().frame_positions(Q_HOME_RIGHT[None, :], ["right_lower_elbow"])[0, 0]
    for name in block_names(runtime):
        position = runtime.definition.camera_of(name).position
        to_camera = np.asarray(position) - world_from_base(elbow)
        to_camera /= np.linalg.norm(to_camera)
        best = np.degrees(np.arccos(np.clip(towards @ to_camera, -1.0, 1.0))).min()
        assert best <= 30.0, f"{name}: the nearest light is {best:.0f} degrees off"
