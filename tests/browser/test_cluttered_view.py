"""The cluttered table in real headless Chromium, seen from its block's default camera.

Every one of its objects, and every one of their label tiles, is clicked where the camera puts
it on screen and must be the one picked (it fills a rank, and a second click removes it again);
ranks chosen with the lists badge the objects with the lists' numbers, empty ranks included.
Screenshots of both blocks' views go to test-artifacts/browser/ (cluttered-*.png,
uncluttered-view.png).
"""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import numpy as np
import pytest

from app.study.definition_loader import load_definition
from app.viewer.labels import LABEL_LIFT, label_spots, lid_z, table_top_z
from app.viewer.projection import project
from app.viewer.scene import world_from_base
from planners import OBJECT_SIZE, load_layout
from tests.support.chromium import CHROMIUM
from tests.support.pages import (
    STEP_TIMEOUT_MS,
    VIEWPORT,
    play_section,
    red_pixels,
    screenshot_when,
    shot,
    until,
    wait_step,
)
from tests.support.paths import CLUTTERED_STUDY

if TYPE_CHECKING:
    from playwright.sync_api import Browser, Page


CLICK_TIMEOUT_MS = 10_000

pytest.importorskip("playwright.sync_api")
pytestmark = pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian chromium is not installed")


def ranked(page: Page) -> list[int | None]:
    return page.eval_on_selector_all(
        "#ranking select", "sels => sels.map(s => s.value === '' ? null : Number(s.value))"
    )


def wait_ranked(page: Page, object_id: int, present: bool) -> None:
    page.wait_for_function(
        "([id, present]) => [...document.querySelectorAll('#ranking select')]"
        ".some(s => s.value == id) === present",
        arg=[str(object_id), present],
        timeout=CLICK_TIMEOUT_MS,
    )


def test_every_cluttered_object_is_picked_where_it_is_seen(
    cluttered_server: str, browser: Browser
) -> None:
    import httpx

    definition = load_definition(CLUTTERED_STUDY)
    assert definition.practice is not None and definition.practice.block == "cluttered"
    layout = load_layout(definition.block("cluttered").layout)
    camera = definition.camera_of("cluttered")
    position, look_at = camera.position, camera.look_at

    favicon = httpx.get(f"{cluttered_server}/favicon.ico")
    assert favicon.status_code == 200 and favicon.headers["content-type"].startswith("image/")

    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    drafts: list[list[int | None]] = []
    page.on(
        "request",
        lambda r: (
            drafts.append(json.loads(r.post_data or "{}").get("ranking"))
            if r.url.endswith("/draft")
            else None
        ),
    )
    page.goto(f"{cluttered_server}/?PROLIFIC_PID=cluttered-test")
    page.click("button[type=submit]")
    wait_step(page, "consent")
    page.click("#consent-agree")
    wait_step(page, "check")
    page.wait_for_selector("#check-continue:not([disabled])")
    page.click("#check-continue")
    wait_step(page, "instructions")
    page.click("#instructions-continue")

    page.wait_for_selector("#play:not([disabled])", timeout=STEP_TIMEOUT_MS)
    frame = page.locator("#viewer")
    screenshot_when(
        frame, page, lambda png: red_pixels(png) > 500, "the 3D canvas does not show the objects"
    )
    shot(page, "cluttered-view")
    assert page.inner_text("#progress-text") == "Practice"
    page.click("#play")
    wait_step(page, "rank")

    box = frame.bounding_box()
    assert box is not None
    spots = label_spots(layout, position, look_at)
    targets = []  # (what is clicked, its object, the world point clicked)
    for obj in layout.objects:
        centre = world_from_base(obj.position)
        targets.append((f"{obj.label}", obj, centre + (0.0, 0.0, OBJECT_SIZE / 2)))
        spot = spots[obj.id]
        z = lid_z(centre) if spot.on_top else table_top_z() + LABEL_LIFT
        tile = np.array([*(centre[:2] + spot.offset), z])
        targets.append((f"{obj.label}'s label", obj, tile))
    missed: list[str] = []
    for what, obj, point in targets:
        x, y = project(point, position, look_at, box["width"], box["height"])
        for present in (True, False):  # the first click ranks it, the second removes it
            page.mouse.click(box["x"] + x, box["y"] + y)
            try:
                wait_ranked(page, obj.id, present)
            except Exception:  # noqa: BLE001 - collect every miss, then fail once
                missed.append(f"{what} (id {obj.id}): got {ranked(page)}")
                break
        if ranked(page) != [None] * definition.ranking_size:
            page.reload()  # a wrong pick: start the next object from empty lists
            wait_step(page, "rank")
            for rank in range(1, definition.ranking_size + 1):
                page.select_option(f"#rank-{rank}", "")
    assert not missed, missed

    # Ranks chosen with the lists, the first and last left empty: the badges keep the lists'
    # numbers (the draft sent to the 3D view has the empty ranks in place).
    chosen = [obj.id for obj in layout.objects[:3]]
    for rank, object_id in enumerate(chosen, start=2):
        page.select_option(f"#rank-{rank}", str(object_id))
    until(page, lambda: bool(drafts) and drafts[-1] == [None, *chosen, None], "no draft sent")
    shot(page, "cluttered-badges")
    page.select_option("#rank-1", str(layout.objects[3].id))
    page.select_option("#rank-5", str(layout.objects[4].id))
    page.click("#submit-ranking")

    # On to the uncluttered block: the rest of the practice, then the cluttered trial.
    play_section(page)
    wait_step(page, "rank")
    for rank, obj in enumerate(layout.objects[:5], start=1):
        page.select_option(f"#rank-{rank}", str(obj.id))
    page.click("#submit-ranking")
    play_section(page)
    for _section in (1, 2):
        play_section(page)
        wait_step(page, "rank")
        assert page.inner_text("#progress-text") == f"Motion 1 of {definition.n_trials - 1}"
        for rank, obj in enumerate(layout.objects[:5], start=1):
            page.select_option(f"#rank-{rank}", str(obj.id))
        page.click("#submit-ranking")
    play_section(page)
    wait_step(page, "play")
    page.wait_for_selector("#play:not([disabled])", timeout=STEP_TIMEOUT_MS)
    assert page.inner_text("#progress-text") == f"Motion 2 of {definition.n_trials - 1}"
    screenshot_when(frame, page, lambda png: red_pixels(png) > 500, "the row is not drawn")
    shot(page, "uncluttered-view")

    # An error shows beside its field: submitting with an empty rank.
    play_section(page)
    wait_step(page, "rank")
    page.click("#submit-ranking")
    page.wait_for_selector("#rank-1-error", timeout=CLICK_TIMEOUT_MS)
    assert page.get_attribute("#rank-1", "aria-invalid") == "true"
    assert page.inner_text("#error") == ""
    context.close()
    assert not errors, errors
