"""The API docs render in Chromium from this server alone: no CDN, no CSP violation."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from tests.support.chromium import CHROMIUM
from tests.support.pages import STEP_TIMEOUT_MS, VIEWPORT, shot

if TYPE_CHECKING:
    from playwright.sync_api import Browser


pytest.importorskip("playwright.sync_api")
pytestmark = pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian chromium is not installed")


# ReDoc's sidebar always asks for its maker's logo from its CDN: the CSP refuses it (the image
# hides itself), and that refusal is the only one allowed.
REDOC_LOGO = "https://cdn.redoc.ly/redoc/logo-mini.svg"


@pytest.mark.parametrize(
    ("path", "rendered", "operations"),
    [
        ("/docs", ".swagger-ui .info .title:has-text('Legible motion study')", ".opblock"),
        ("/redoc", "h1:has-text('Legible motion study')", "text=Store the ranking"),
    ],
)
def test_the_api_docs_need_no_other_host(
    server: str, browser: Browser, path: str, rendered: str, operations: str
) -> None:
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    answered: list[str] = []  # every response the page got, from wherever
    console: list[str] = []
    page.on("response", lambda r: answered.append(r.url))
    page.on("console", lambda message: console.append(message.text))
    page.goto(f"{server}{path}")
    page.wait_for_selector(rendered, timeout=STEP_TIMEOUT_MS)
    page.wait_for_selector(operations, timeout=STEP_TIMEOUT_MS)
    shot(page, f"api{path.replace('/', '-')}")
    context.close()
    elsewhere = [url for url in answered if not url.startswith((server, "blob:", "data:"))]
    assert elsewhere == []
    refused = [text for text in console if "Content Security Policy" in text]
    assert all(REDOC_LOGO in text for text in refused), refused
