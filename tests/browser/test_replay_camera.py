"""A replay plays from the camera the participant had: the replay's first frame shows the
objects where the participant's own view showed them (the same camera pose), not where the
study's overview camera would put them."""

from __future__ import annotations

import io
from typing import TYPE_CHECKING

import numpy as np
import pytest

from app.study.definition_loader import load_definition
from app.viewer.camera import Camera
from app.viewer.projection import project
from app.viewer.scene import world_from_base
from planners import OBJECT_SIZE, Layout, load_layout
from tests.support.chromium import CHROMIUM
from tests.support.pages import (
    STEP_TIMEOUT_MS,
    VIEWPORT,
    play_section,
    red_pixels,
    screenshot_when,
    shot,
    wait_step,
)
from tests.support.paths import CLUTTERED_STUDY
from tests.support.settings import ADMIN_PASSWORD

if TYPE_CHECKING:
    from playwright.sync_api import Browser


# An object is "where the camera puts it" when the pixels around that spot have its colour.
COLOUR_DISTANCE = 60.0
PATCH_PX = 2

pytest.importorskip("playwright.sync_api")
pytestmark = pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian chromium is not installed")


def objects_in_place(png: bytes, layout: Layout, camera: Camera) -> int:
    """How many objects show their colour where `camera` projects the middle of their side
    that faces it (in this screenshot's size)."""
    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=float)
    height, width = rgb.shape[:2]
    position, look_at = camera.position, camera.look_at
    found = 0
    for obj in layout.objects:
        centre = world_from_base(obj.position)
        toward = np.asarray(position, float)[:2] - centre[:2]
        toward /= np.linalg.norm(toward)
        side = centre + np.array([*(toward * OBJECT_SIZE * 0.45), -OBJECT_SIZE * 0.2])
        x, y = project(side, position, look_at, width, height)
        if not (
            np.isfinite(x)
            and PATCH_PX <= x < width - PATCH_PX
            and PATCH_PX <= y < height - PATCH_PX
        ):
            continue
        patch = rgb[
            int(y) - PATCH_PX : int(y) + PATCH_PX + 1, int(x) - PATCH_PX : int(x) + PATCH_PX + 1
        ]
        seen = patch.reshape(-1, 3)
        wanted = np.array(obj.rgb, dtype=float)
        # Shading darkens a face: compare the colour's direction and allow for brightness.
        best = min(
            float(np.linalg.norm(pixel / max(pixel.sum(), 1) * wanted.sum() - wanted))
            for pixel in seen
        )
        found += best < COLOUR_DISTANCE
    return found


def test_a_replay_plays_from_the_participants_camera(
    cluttered_server: str, browser: Browser
) -> None:
    definition = load_definition(CLUTTERED_STUDY)
    layout = load_layout(definition.block("cluttered").layout)
    theirs = definition.camera_of("cluttered")
    overview = definition.viewer.camera
    assert not np.allclose(theirs.position, overview.position)  # the test tells the two apart

    participant = browser.new_context(viewport=VIEWPORT)
    page = participant.new_page()
    page.goto(f"{cluttered_server}/?PROLIFIC_PID=replay-camera")
    page.click("button[type=submit]")
    wait_step(page, "consent")
    page.click("#consent-agree")
    wait_step(page, "check")
    page.wait_for_selector("#check-continue:not([disabled])")
    page.click("#check-continue")
    wait_step(page, "instructions")
    page.click("#instructions-continue")
    token = page.url.rsplit("/", 1)[1]
    frame = page.locator("#viewer")
    own = screenshot_when(
        frame, page, lambda png: red_pixels(png) > 500, "the participant's view is not drawn"
    )
    play_section(page)
    wait_step(page, "rank")
    for rank, obj in enumerate(layout.objects[:5], start=1):
        page.select_option(f"#rank-{rank}", str(obj.id))
    page.click("#submit-ranking")
    wait_step(page, "play")
    participant.close()

    experimenter = browser.new_context(viewport=VIEWPORT)
    admin = experimenter.new_page()
    admin.goto(f"{cluttered_server}/admin/participants/{token}/replay/0")
    admin.wait_for_selector("input[name=password]")
    admin.fill("input[name=password]", ADMIN_PASSWORD)
    admin.click("button[type=submit]")
    admin.wait_for_selector("h1:has-text('Replay')", timeout=STEP_TIMEOUT_MS)
    replay_frame = admin.locator("iframe.viewer-frame")
    replay = screenshot_when(
        replay_frame,
        admin,
        lambda png: objects_in_place(png, layout, theirs) >= 0.8 * len(layout.objects),
        "the replay does not show the objects where the participant's camera did",
    )
    shot(admin, "replay-from-their-camera")
    experimenter.close()
    n = len(layout.objects)
    assert objects_in_place(own, layout, theirs) >= 0.8 * n  # the participant's own view
    assert objects_in_place(replay, layout, overview) < 0.5 * n  # not the overview's
