"""Browser tests' fixtures: the live server with the 3D view, and one Chromium per module."""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import pytest

from tests.support.chromium import CHROMIUM, CHROMIUM_ARGS
from tests.support.live import LiveServer
from tests.support.paths import CLUTTERED_STUDY

if TYPE_CHECKING:
    from playwright.sync_api import Browser


@pytest.fixture
def server(live_server: LiveServer) -> str:
    """The small study served over TCP with the 3D view on, playback 4x."""
    return live_server(viewer_speed=4.0)


@pytest.fixture
def cluttered_server(live_server: LiveServer) -> str:
    """The cluttered test study (both tables) served over TCP with the 3D view on, playback 4x."""
    return live_server(viewer_speed=4.0, definition=CLUTTERED_STUDY)


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    """Debian's Chromium, headless (skips the test where Playwright or Chromium is missing)."""
    if not CHROMIUM.exists():
        pytest.skip("Debian chromium is not installed")
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as p:
        instance = p.chromium.launch(
            executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS
        )
        yield instance
        instance.close()
