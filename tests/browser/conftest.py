"""Browser tests' fixtures: a live server with the 3D view, and one Chromium per module."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from app.core.config import Settings
from app.simulate.chromium import CHROMIUM, CHROMIUM_ARGS
from tests.conftest import serve_in_thread, with_viewer

CLUTTERED_STUDY = Path(__file__).resolve().parent / "cluttered_study.toml"


@pytest.fixture
def server(settings: Settings, mesh_cache: Path) -> Iterator[str]:
    """The small study served over TCP with the 3D view on, playback 4x."""
    with serve_in_thread(with_viewer(settings, mesh_cache, playback_speed=4.0)) as address:
        yield f"http://{address}"


@pytest.fixture
def cluttered_server(settings: Settings, mesh_cache: Path) -> Iterator[str]:
    """The cluttered test study (both tables) served over TCP with the 3D view on, playback 4x."""
    study = settings.model_copy(update={"definition": CLUTTERED_STUDY})
    with serve_in_thread(with_viewer(study, mesh_cache, playback_speed=4.0)) as address:
        yield f"http://{address}"


@pytest.fixture(scope="module")
def browser() -> Iterator[object]:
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
