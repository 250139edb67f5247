"""The page under a failing connection, in Chromium: submissions that fail on the way are sent
again with the same idempotency key while "Reconnecting…" shows, and are stored once; a lost
response (stored, but never received) is resolved by the retry. The pages and the 3D view run
under the security headers without a single CSP violation."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import httpx
import pytest

from tests.support.chromium import CHROMIUM
from tests.support.pages import (
    VIEWPORT,
    play_section,
    red_pixels,
    screenshot_when,
    shot,
    until,
    wait_step,
)
from tests.support.settings import ADMIN_PASSWORD

if TYPE_CHECKING:
    from playwright.sync_api import Browser, Route


pytest.importorskip("playwright.sync_api")
pytestmark = pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian chromium is not installed")


def test_failed_submissions_are_retried_with_the_same_key(server: str, browser: Browser) -> None:
    context = browser.new_context(viewport=VIEWPORT)
    page = context.new_page()
    console: list[str] = []
    page.on("console", lambda message: console.append(message.text))

    consent_bodies: list[dict] = []

    def flaky_consent(route: Route) -> None:
        consent_bodies.append(json.loads(route.request.post_data or "{}"))
        if len(consent_bodies) == 1:
            route.abort("internetdisconnected")  # no connection at all
        elif len(consent_bodies) == 2:
            shot(page, "10-reconnecting")
            route.fulfill(
                status=503,
                headers={"Retry-After": "1", "Content-Type": "application/json"},
                body='{"detail": "the study is busy right now"}',
            )
        else:
            route.continue_()

    page.goto(f"{server}/?PROLIFIC_PID=flaky-network")
    page.click("button[type=submit]")
    wait_step(page, "consent")
    page.route("**/answers", flaky_consent)
    page.click("#consent-agree")
    page.wait_for_selector("#connection:not([hidden])", timeout=10_000)
    assert "Reconnecting" in page.inner_text("#connection")
    wait_step(page, "check")
    assert page.is_hidden("#connection")
    page.unroute("**/answers")
    assert len(consent_bodies) == 3
    keys = {body["idempotency_key"] for body in consent_bodies}
    assert len(keys) == 1 and None not in keys

    page.wait_for_selector("#check-continue:not([disabled])")
    page.click("#check-continue")
    wait_step(page, "instructions")
    page.click("#instructions-continue")
    play_section(page)
    wait_step(page, "rank")

    # The first ranking reaches the server and is stored, but its response is lost.
    ranking_bodies: list[dict] = []

    def lost_response(route: Route) -> None:
        ranking_bodies.append(json.loads(route.request.post_data or "{}"))
        if len(ranking_bodies) == 1:
            route.fetch()  # delivered to the server...
            route.abort("connectionreset")  # ...and the answer never comes back
        else:
            route.continue_()

    page.route("**/rankings", lost_response)
    for rank, object_id in enumerate([2, 1, 3, 4, 5], start=1):
        page.select_option(f"#rank-{rank}", str(object_id))
    page.click("#submit-ranking")
    wait_step(page, "play")  # a poll may see the stored ranking before the retry is sent
    until(page, lambda: len(ranking_bodies) >= 2, "the failed ranking was never sent again")
    page.unroute("**/rankings")
    assert len(ranking_bodies) == 2
    assert ranking_bodies[0] == ranking_bodies[1]  # same ranking, same key
    assert page.inner_text("#error") == ""

    # Section 2 is ranked in another tab just before this page's ranking arrives: the server
    # keeps the first (409 with it) and the page says which ranking counts.
    def ranked_elsewhere_first(route: Route) -> None:
        body = json.loads(route.request.post_data or "{}")
        other = {**body, "ranking": [5, 4, 3, 2, 1], "idempotency_key": "another-tab-key"}
        httpx.post(route.request.url, json=other).raise_for_status()
        route.continue_()

    play_section(page)
    wait_step(page, "rank")
    page.route("**/rankings", ranked_elsewhere_first)
    for rank, object_id in enumerate([1, 2, 3, 4, 5], start=1):
        page.select_option(f"#rank-{rank}", str(object_id))
    page.click("#submit-ranking")
    wait_step(page, "play")
    page.unroute("**/rankings")
    kept = page.wait_for_selector(".kept")
    assert kept is not None and "that ranking was kept: 1st" in kept.inner_text()
    shot(page, "11-kept-ranking")
    assert page.inner_text("#error") == ""

    frame = page.locator("#viewer")
    screenshot_when(
        frame, page, lambda png: red_pixels(png) > 2000, "the 3D view does not show the robot"
    )
    context.close()

    record = httpx.get(f"{server}/api/admin/participants", auth=("admin", ADMIN_PASSWORD)).json()
    (participant,) = record["participants"]
    assert [a["kind"] for a in participant["answers"]] == ["consent", "check", "instructions"]
    practice = participant["trials"][0]
    # Section 1 stored once; section 2 as the other tab ranked it.
    assert [r["ranking"] for r in practice["rankings"]] == [[2, 1, 3, 4, 5], [5, 4, 3, 2, 1]]
    violations = [text for text in console if "Content Security Policy" in text]
    assert violations == []
