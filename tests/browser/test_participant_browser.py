"""A participant in real headless Chromium: consent, a trial ranked by 3D clicks, a reload in
the middle, the questionnaire and completion; the 3D canvas must show the robot, and the arm
must have moved when a section has played.

Uses Debian's /usr/bin/chromium (the Makefile installs it) through Playwright; no browser is
downloaded. Screenshots go to test-artifacts/browser/.
"""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING

import numpy as np
import pytest

from app.core.config import Settings
from app.vocabulary import ordinal
from planners import BASE_HEIGHT_IN_WORLD, load_layout
from tests.support.chromium import CHROMIUM
from tests.support.pages import (
    ARTIFACTS,
    STEP_TIMEOUT_MS,
    VIEWPORT,
    changed_pixels,
    play_section,
    red_pixels,
    screenshot_when,
    shot,
    until,
    wait_step,
)
from tests.support.settings import ADMIN_PASSWORD

if TYPE_CHECKING:
    from playwright.sync_api import Browser


FOV_Y_DEG = 75.0  # viser's (three.js) default vertical field of view

pytest.importorskip("playwright.sync_api")
pytestmark = pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian chromium is not installed")


def screen_point(
    p_world: np.ndarray, camera: tuple, look_at: tuple, width: float, height: float
) -> tuple[float, float]:
    """Pixel of a world point in the viewer (pinhole camera, z up). Shape: (3,) -> (x, y)."""
    c, target = np.asarray(camera, float), np.asarray(look_at, float)
    forward = (target - c) / np.linalg.norm(target - c)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    d = p_world - c
    depth = d @ forward
    tan_half = math.tan(math.radians(FOV_Y_DEG) / 2)
    x_ndc = (d @ right) / (depth * tan_half * width / height)
    y_ndc = (d @ up) / (depth * tan_half)
    return (x_ndc + 1) / 2 * width, (1 - y_ndc) / 2 * height


def test_a_participant_takes_the_study_in_chromium(
    server: str, browser: Browser, settings: Settings
) -> None:
    import httpx

    from app.study.definition_loader import load_definition

    definition = load_definition(settings.definition)
    camera = definition.viewer.camera
    layout = load_layout(definition.blocks[0].layout)
    for old in ARTIFACTS.glob("0*.png"):  # this test's screenshots (other tests keep theirs)
        old.unlink()

    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    errors: list[str] = []  # uncaught script errors, in the page or the 3D frame
    page.on("pageerror", lambda error: errors.append(str(error)))
    answers: list[dict] = []  # what the page submits for the steps before the motions
    page.on(
        "request",
        lambda r: (
            answers.append(json.loads(r.post_data or "{}"))
            if r.method == "POST" and r.url.endswith("/answers")
            else None
        ),
    )
    page.goto(f"{server}/?PROLIFIC_PID=browser-test")
    shot(page, "01-welcome")
    page.click("button[type=submit]")
    wait_step(page, "consent")
    shot(page, "02-consent")
    page.click("#consent-agree")
    wait_step(page, "check")
    page.wait_for_selector("#check-continue:not([disabled])")
    page.click("#check-continue")
    wait_step(page, "instructions")
    page.click("#instructions-continue")

    # Practice trial, section 1: the 3D view shows the robot before anything moves.
    play_section_ready = page.wait_for_selector("#play:not([disabled])", timeout=STEP_TIMEOUT_MS)
    assert play_section_ready is not None
    frame = page.locator("#viewer")
    at_rest = screenshot_when(
        frame, page, lambda png: red_pixels(png) > 2000, "the 3D canvas does not show the robot"
    )
    # The view is drawn and attached: "Connecting the 3D view…" has gone, Play is offered.
    until(page, lambda: page.inner_text("#status") == "", "'Connecting the 3D view' stays")
    assert page.is_enabled("#play")
    # Headless Chromium draws WebGL in software (SwiftShader): viser's canvas without
    # multisampling (the default study's viewer.antialias = "auto").
    drawn = (
        page.frame_locator("#viewer")
        .locator("canvas")
        .first.evaluate(
            "c => ({software: window.__viewerSoftwareGL,"
            " antialias: (c.getContext('webgl2') || c.getContext('webgl')).getContextAttributes()"
            ".antialias})"
        )
    )
    assert drawn == {"software": True, "antialias": False}, drawn
    # ... and the check told the server so (participants.csv: check_software_gl).
    (check,) = [a["value"] for a in answers if a.get("step") == 1]
    assert check["webgl"] is True and check["software_gl"] is True, check
    shot(page, "03-practice-before-play")
    page.click("#play")
    wait_step(page, "rank")
    # The section's poses reached viser's own client: the arm is drawn where the section ended.
    screenshot_when(
        frame, page, lambda png: changed_pixels(at_rest, png) > 1000, "the arm did not move"
    )
    shot(page, "04-practice-rank")

    # Rank by clicking objects in the 3D view: each click fills the next rank.
    box = frame.bounding_box()
    assert box is not None
    order = [3, 1, 5, 2, 4]
    for rank, object_id in enumerate(order, start=1):
        p_world = layout.by_id(object_id).position + np.array([0, 0, BASE_HEIGHT_IN_WORLD])
        x, y = screen_point(p_world, camera.position, camera.look_at, box["width"], box["height"])
        page.mouse.click(box["x"] + x, box["y"] + y)
        page.wait_for_function(
            "(id) => [...document.querySelectorAll('#ranking select')].some(s => s.value == id)",
            arg=str(object_id),
            timeout=10_000,
        )
        # The page says what the click did, beside the lists.
        said = page.inner_text("#pick-feedback")
        label = layout.by_id(object_id).label
        assert label in said and f"ranked {ordinal(rank)}" in said, said
    chosen = [int(page.input_value(f"#rank-{i}")) for i in range(1, 6)]
    assert chosen == order
    shot(page, "05-ranked-by-3d-clicks")
    page.click("#submit-ranking")

    # Section 2, then a reload in the middle of ranking: same step, same trial.
    play_section(page)
    wait_step(page, "rank")
    before = page.inner_text("#progress-text")
    page.reload()
    wait_step(page, "rank")
    assert page.inner_text("#progress-text") == before
    screenshot_when(
        frame,
        page,
        lambda png: red_pixels(png) > 2000,
        "the 3D view did not come back after reload",
    )
    shot(page, "06-after-reload")
    for rank, object_id in enumerate([1, 2, 3, 4, 5], start=1):  # with the keyboard-able lists
        page.select_option(f"#rank-{rank}", str(object_id))
    page.click("#submit-ranking")
    play_section(page)  # section 3 completes the reach

    # The study trial, ranked with the lists.
    for _section in (1, 2):
        play_section(page)
        wait_step(page, "rank")
        for rank, object_id in enumerate([5, 4, 3, 2, 1], start=1):
            page.select_option(f"#rank-{rank}", str(object_id))
        page.click("#submit-ranking")
    play_section(page)

    wait_step(page, "question")
    page.fill("#answer-more_legible", "Move more slowly near the objects.")
    shot(page, "07-question")
    page.click("#submit-answer")
    wait_step(page, "demographics")
    page.fill("#answer-age", "34")
    assert page.is_hidden("#answer-gender-text")  # opened by "Self-described" only
    page.select_option("#answer-gender", "Self-described")
    page.fill("#answer-gender-text", "agender")
    page.select_option("#answer-handedness", "Prefer not to say")
    shot(page, "08-demographics")
    page.click("#submit-answer")
    wait_step(page, "done")
    assert page.inner_text("#completion-code") == "TEST-CODE"
    shot(page, "09-done")
    context.close()
    assert not errors, errors

    record = httpx.get(f"{server}/api/admin/participants", auth=("admin", ADMIN_PASSWORD)).json()
    (participant,) = record["participants"]
    assert participant["status"] == "completed"
    practice = participant["trials"][0]
    assert practice["rankings"][0]["ranking"] == order
    assert [a["kind"] for a in participant["answers"]] == [
        "consent",
        "check",
        "instructions",
        "question",
        "demographics",
    ]
