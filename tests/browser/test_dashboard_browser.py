"""An experimenter in real headless Chromium: signs in, opens every dashboard page, excludes a
participant, plays a preview and a replay in 3D, and signs out.

Screenshots go to test-artifacts/dashboard/.
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import TYPE_CHECKING

import httpx
import pytest

from tests.support.bot import walk
from tests.support.chromium import CHROMIUM
from tests.support.live import LiveServer
from tests.support.pages import changed_pixels, red_pixels, screenshot_when, until
from tests.support.settings import ADMIN_PASSWORD

if TYPE_CHECKING:
    from playwright.sync_api import Browser, Locator, Page


ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts" / "dashboard"
VIEWPORT = {"width": 1400, "height": 900}
TIMEOUT_MS = 60_000
ROBOT_RED_PIXELS = 500  # Baxter's red shell, in a 1400 x 900 view of the robot
MOVED_PIXELS = 1000  # the arm has moved on screen

pytest.importorskip("playwright.sync_api")
pytestmark = pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian chromium is not installed")


@pytest.fixture
def dashboard_server(live_server: LiveServer) -> str:
    """The small study with the 3D server on; participants' sections play without a viewer."""
    return live_server(viewer_speed=4.0, require_viewer=False)


def shot(page: Page, name: str) -> None:
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / f"{name}.png"), full_page=True)


def frame_shows_the_robot(page: Page) -> int:
    """Red pixels of the 3D frame once the robot is in it (waits for them)."""
    frame = page.locator("iframe.viewer-frame")
    frame.wait_for(timeout=TIMEOUT_MS)
    shown = screenshot_when(
        frame, page, lambda png: red_pixels(png) > ROBOT_RED_PIXELS, "the robot in the 3D view"
    )
    return red_pixels(shown)


def play_and_see_the_arm_move(page: Page) -> None:
    """Play section 1 and wait until the 3D frame differs from its still picture."""
    frame = page.locator("iframe.viewer-frame")
    still = frame.screenshot()
    page.click("button:has-text('Play section 1')")
    page.wait_for_selector(".play-status:has-text('Playing section 1')", timeout=TIMEOUT_MS)
    screenshot_when(
        frame, page, lambda png: changed_pixels(still, png) > MOVED_PIXELS, "the arm moving"
    )


def _loaded(image: Locator) -> bool:
    box = image.bounding_box()
    return box is not None and box["height"] > 150


def test_an_experimenter_works_the_dashboard_in_chromium(
    dashboard_server: str, browser: Browser
) -> None:
    with httpx.Client(base_url=dashboard_server, timeout=30) as http:
        completer = walk(http, url_params={"PROLIFIC_PID": "5f1a2b3c"})
        walk(http, decline=True)
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    problems: list[str] = []
    page.on("pageerror", lambda error: problems.append(str(error)))
    try:
        # Signing in: the dashboard sends a stranger to the sign-in form first.
        page.goto(f"{dashboard_server}/admin/participants")
        page.wait_for_selector("input[name=password]")
        page.fill("input[name=password]", "not the password")
        page.click("button[type=submit]")
        page.wait_for_selector("text=Wrong password.")
        page.fill("input[name=password]", ADMIN_PASSWORD)
        page.click("button[type=submit]")
        page.wait_for_selector("h1:has-text('Participants')")
        assert page.url.endswith("/admin/participants")
        shot(page, "participants")

        page.click("nav >> text=Overview")
        page.wait_for_selector("h2:has-text('Funnel')")
        live = page.locator("table.funnel tr", has_text="live")
        assert "2" in live.inner_text()  # the completer, the decliner (and the bot's extras)
        shot(page, "overview")
        # It refreshes itself: a new participant shows up without a reload.
        enrolled = page.locator("table.funnel tr.total td.num").first
        before = int(enrolled.inner_text())
        httpx.post(f"{dashboard_server}/api/participants", json={}).raise_for_status()
        until(page, lambda: int(enrolled.inner_text()) == before + 1, "the Overview refreshed")

        # A participant's page: their rankings by label, their answers; then exclude them.
        page.goto(f"{dashboard_server}/admin/participants?search=5f1a2b3c")
        page.click(f"a[href='/admin/participants/{completer.token}']")
        page.wait_for_selector("h2:has-text('Schedule, plays and rankings')")
        assert "completed" in page.inner_text("dl.facts")
        shot(page, "participant")
        page.fill("#exclude-reason", "pilot colleague, not a real participant")
        page.check("input[name=confirm]")
        page.click("button:has-text('Exclude')")
        page.wait_for_selector("text=Participant excluded.")
        assert "pilot colleague" in page.inner_text("body")

        page.goto(f"{dashboard_server}/admin/participants?excluded=yes")
        page.wait_for_selector("tr.excluded")
        assert page.locator("tr.excluded").count() == 1

        # Downloads: the page, then the zip with every export file.
        page.click("nav >> text=Downloads")
        page.wait_for_selector("h2:has-text('responses.csv')")
        shot(page, "downloads")
        with page.expect_download(timeout=TIMEOUT_MS) as download:
            page.click("button:has-text('Download the zip')")
        archive = zipfile.ZipFile(download.value.path())
        names = set(archive.namelist())
        assert {"responses.csv", "participants.csv", "codebook.csv", "analysis.csv"} <= names
        assert b"5f1a2b3c" not in archive.read("participants.csv")  # hashed by default

        # Analysis: tables and figures (images from their own routes), switches.
        # The only completer is excluded now: nothing to analyse until they are included.
        page.click("nav >> text=Analysis")
        page.wait_for_selector("text=No rankings match the selection")
        page.check("input[name=excluded]")
        page.check("input[name=models]")
        page.click("button:has-text('Analyse')")
        page.wait_for_selector("h2:has-text('Mixed-effects models')", timeout=TIMEOUT_MS)
        assert page.locator("input[name=excluded]:checked").count() == 1
        images = page.locator("figure img")
        assert images.count() >= 3
        for i in range(images.count()):  # each figure is drawn by its own request
            image = images.nth(i)
            until(page, lambda image=image: _loaded(image), f"figure {i + 1} loaded")
        shot(page, "analysis")

        page.click("nav >> text=Study")
        page.wait_for_selector("h2:has-text('Layouts')")
        assert "xi (paper)" in page.inner_text("body")
        shot(page, "study")

        # A preview in 3D: choose a motion, see the robot, play its first section.
        page.click("nav >> text=Preview")
        page.click("form.filters button[type=submit]")
        assert frame_shows_the_robot(page) > ROBOT_RED_PIXELS
        play_and_see_the_arm_move(page)
        shot(page, "preview")

        # A replay of what the completer saw on their first trial.
        page.goto(f"{dashboard_server}/admin/participants/{completer.token}")
        page.click("a:has-text('replay') >> nth=0")
        page.wait_for_selector("button:has-text('Play section 1')")
        assert frame_shows_the_robot(page) > ROBOT_RED_PIXELS
        play_and_see_the_arm_move(page)
        shot(page, "replay")

        page.click("button:has-text('Sign out')")
        page.wait_for_selector("input[name=password]")
        page.goto(f"{dashboard_server}/admin")
        page.wait_for_selector("input[name=password]")  # signed out for good
    finally:
        context.close()
    assert not problems, problems
