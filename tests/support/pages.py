"""What the browser tests share: the window, screenshots, steps, and waits for a state.

A browser test never sleeps for a state: it polls the page (or a screenshot) until the state
is there, and fails only when it has not come for a long while (a hang, not a slow machine).
"""

from __future__ import annotations

import io
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts" / "browser"
VIEWPORT = {"width": 1400, "height": 850}
STEP_TIMEOUT_MS = 60_000
STATE_TIMEOUT_S = 60.0  # a state waited for that has not come by then: the test fails
POLL_MS = 200


def red_pixels(png: bytes) -> int:
    """Pixels of the robot's red (Baxter's colour) in a screenshot."""
    from PIL import Image

    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int)
    return int(((rgb[..., 0] > 150) & (rgb[..., 1] < 80) & (rgb[..., 2] < 80)).sum())


def changed_pixels(before: bytes, after: bytes) -> int:
    """Pixels whose colour differs clearly between two screenshots of the same size."""
    from PIL import Image

    a, b = (
        np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), dtype=int) for png in (before, after)
    )
    return int((np.abs(a - b).sum(axis=2) > 60).sum())


def screenshot_when(locator: Any, page: Any, shows: Callable[[bytes], bool], what: str) -> bytes:
    """The first screenshot of `locator` for which `shows(png)`; AssertionError naming `what`
    if none does within STATE_TIMEOUT_S."""
    deadline = time.monotonic() + STATE_TIMEOUT_S
    while True:
        png: bytes = locator.screenshot()
        if shows(png):
            return png
        assert time.monotonic() < deadline, what
        page.wait_for_timeout(POLL_MS)


def until(page: Any, condition: Callable[[], bool], what: str) -> None:
    """Poll `condition` (between page events) until it holds; AssertionError naming `what`."""
    deadline = time.monotonic() + STATE_TIMEOUT_S
    while not condition():
        assert time.monotonic() < deadline, what
        page.wait_for_timeout(POLL_MS)


def shot(page: Any, name: str, *, folder: Path = ARTIFACTS, full_page: bool = False) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.png"
    page.screenshot(path=str(path), full_page=full_page)
    return path


def wait_step(page: Any, kind: str) -> None:
    page.wait_for_selector(f"body[data-step='{kind}']", timeout=STEP_TIMEOUT_MS)


def play_section(page: Any) -> None:
    wait_step(page, "play")
    page.wait_for_selector("#play:not([disabled])", timeout=STEP_TIMEOUT_MS)
    page.click("#play")
