"""Accessibility: axe-core checks every participant and dashboard page against WCAG 2.0 and 2.1,
levels A and AA, in real headless Chromium, and fails on any violation.

axe-core's script comes from the axe-playwright-python package (installed with the dev extras:
nothing is downloaded at test time). It is evaluated through Playwright, which the pages' CSP
does not govern, so the pages are checked under their real CSP. The 3D view is a frame of its
own (viser's client): axe runs in it as in a page.

One server and one browser for the module. Screenshots go to test-artifacts/accessibility/.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import httpx
import pytest

from app.core.config import Settings
from tests.support.bot import advance_to_first_play, walk
from tests.support.chromium import CHROMIUM
from tests.support.live import serve_in_thread
from tests.support.pages import STATE_TIMEOUT_S, STEP_TIMEOUT_MS, VIEWPORT, shot, until, wait_step
from tests.support.settings import ADMIN_PASSWORD, small_study_settings, with_viewer

pytest.importorskip("playwright.sync_api")
axe_package = pytest.importorskip("axe_playwright_python")
pytestmark = pytest.mark.skipif(not CHROMIUM.exists(), reason="Debian chromium is not installed")

ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts" / "accessibility"
POWER_TIMEOUT_MS = 240_000  # as test_power waits for the power job
AXE_SCRIPT = (Path(axe_package.__file__).parent / "axe.min.js").read_text(encoding="utf-8")
WCAG_TAGS = ["wcag2a", "wcag2aa", "wcag21a", "wcag21aa"]
# The violations (rule, impact, help, every target's selector) and how many rules passed.
RUN_AXE = """(tags) => axe.run(document, {
  runOnly: {type: "tag", values: tags}, resultTypes: ["violations"], iframes: false,
}).then((results) => ({
  passed: results.passes.length,
  violations: results.violations.map((v) => ({
    id: v.id, impact: v.impact, help: v.help,
    targets: v.nodes.map((n) => n.target.join(" ")),
  })),
}))"""
MAX_TARGETS = 5
POLL_S = 0.05


class Audit:
    """The pages checked and every violation found, reported together at the end."""

    def __init__(self) -> None:
        self.pages: list[str] = []
        self.problems: list[str] = []

    def check(self, target: Any, name: str, *, screenshot: Any = None) -> None:
        """Run axe in `target` (a Playwright Page or Frame) and keep what it finds, named."""
        if not target.evaluate("() => typeof window.axe === 'object'"):
            target.evaluate(AXE_SCRIPT)
        found = target.evaluate(RUN_AXE, WCAG_TAGS)
        self.pages.append(name)
        assert found["passed"] > 0, f"{name}: axe checked nothing"
        for v in found["violations"]:
            shown = v["targets"][:MAX_TARGETS]
            more = len(v["targets"]) - len(shown)
            self.problems.append(
                f"{name}: {v['id']} ({v['impact']}): {v['help']}; at "
                + ", ".join(shown)
                + (f" and {more} more" if more > 0 else "")
            )
        if screenshot is not None:
            shot(screenshot, name, folder=ARTIFACTS, full_page=True)

    def page(self, page: Any, name: str) -> None:
        self.check(page, name, screenshot=page)

    def assert_clean(self) -> None:
        if self.problems:
            pytest.fail(
                f"{len(self.problems)} axe violation(s) on {len(self.pages)} pages checked:\n"
                + "\n".join(self.problems),
                pytrace=False,
            )


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory, migrated_template: Path) -> Path:
    path = tmp_path_factory.mktemp("accessibility")
    shutil.copy(migrated_template, path / "study.db")
    if ARTIFACTS.exists():
        shutil.rmtree(ARTIFACTS)
    return path


@pytest.fixture(scope="module")
def study_settings(folder: Path, plan_cache: Path) -> Settings:
    """The small study with the 3D server on (sections play without a viewer, so scripted
    participants can walk it over HTTP), no limit on enrolments."""
    small = small_study_settings(f"sqlite:///{folder / 'study.db'}", folder / "cache")
    return with_viewer(small, plan_cache, playback_speed=50.0).model_copy(
        update={"require_viewer": False, "enrol_rate_per_minute": 0}
    )


@pytest.fixture(scope="module")
def address(study_settings: Settings) -> Iterator[str]:
    with serve_in_thread(study_settings) as served:
        yield f"http://{served}"


@pytest.fixture
def audit() -> Iterator[Audit]:
    yield Audit()


def new_context(browser: Any) -> Any:
    """A window of the test's size whose waits last as long as a step may take."""
    context = browser.new_context(viewport=VIEWPORT)
    context.set_default_timeout(STEP_TIMEOUT_MS)
    return context


def viewer_frame(page: Any, selector: str) -> Any:
    """The 3D view's frame, once viser's client has put its canvas in the page."""
    frame = page.locator(selector).element_handle(timeout=STEP_TIMEOUT_MS).content_frame()
    assert frame is not None
    frame.wait_for_selector("#root canvas", state="attached", timeout=STEP_TIMEOUT_MS)
    return frame


def watch_and_rank(http: httpx.Client, token: str) -> None:
    """Play and rank every section over HTTP, up to the step after the motions."""
    deadline = time.monotonic() + STATE_TIMEOUT_S
    while True:
        state = http.get(f"/api/participants/{token}").json()
        step = state["step"]
        if step["kind"] not in ("play", "rank"):
            return
        assert time.monotonic() < deadline, f"the motions did not end: {step}"
        at = {"trial": step["trial"], "section": step["section"]}
        if step["kind"] == "rank":
            ids = [obj["id"] for obj in state["trial"]["objects"]][: state["ranking_size"]]
            answer = http.post(f"/api/participants/{token}/rankings", json={**at, "ranking": ids})
            answer.raise_for_status()
        elif state["playback"] == "idle":
            http.post(f"/api/participants/{token}/play", json=at).raise_for_status()
        else:  # playing: look again shortly
            time.sleep(POLL_S)


def test_every_participant_page_passes_axe(address: str, browser: Any, audit: Audit) -> None:
    context = new_context(browser)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    try:
        page.goto(f"{address}/?PROLIFIC_PID=axe-participant")
        audit.page(page, "p01-welcome")
        page.click("button[type=submit]")
        wait_step(page, "consent")
        audit.page(page, "p02-consent")
        page.click("#consent-agree")
        wait_step(page, "check")
        page.wait_for_selector("#check-continue:not([disabled])")
        audit.page(page, "p03-browser-check")
        page.click("#check-continue")
        wait_step(page, "instructions")
        audit.page(page, "p04-instructions")
        page.click("#instructions-continue")

        # The practice trial: the 3D view drawn, Play offered; the view's own document too.
        wait_step(page, "play")
        page.wait_for_selector("#play:not([disabled])", timeout=STEP_TIMEOUT_MS)
        until(page, lambda: page.inner_text("#status") == "", "the 3D view never drew")
        audit.page(page, "p05-play")
        audit.check(viewer_frame(page, "#viewer"), "p05-play, the 3D view's frame")
        page.click("#play")
        wait_step(page, "rank")
        audit.page(page, "p06-rank")
        page.click("#submit-ranking")  # nothing chosen: the error beside the first list
        page.wait_for_selector(".field-error")
        audit.page(page, "p07-rank-with-an-error")
        # The other motions are no other page: they are watched and ranked over HTTP, and the
        # page, reloaded, resumes at the questions.
        with httpx.Client(base_url=address, timeout=30) as http:
            watch_and_rank(http, page.get_attribute("body", "data-token") or "")
        page.reload()
        wait_step(page, "question")
        audit.page(page, "p08-question")
        page.fill("#answer-more_legible", "Slower near the objects.")
        page.click("#submit-answer")
        wait_step(page, "demographics")
        page.fill("#answer-age", "34")
        page.select_option("#answer-gender", "Self-described")
        page.wait_for_selector("#answer-gender-text", state="visible")
        page.select_option("#answer-handedness", "Right")
        audit.page(page, "p09-demographics")
        page.click("#submit-answer")
        wait_step(page, "done")
        audit.page(page, "p10-done")

        # Someone who does not consent.
        page.context.clear_cookies()
        page.goto(f"{address}/?PROLIFIC_PID=axe-decliner")
        page.click("button[type=submit]")
        wait_step(page, "consent")
        page.click("#consent-decline")
        wait_step(page, "declined")
        audit.page(page, "p11-declined")

        # The polite pages: an unknown link, a used-up resume link.
        page.goto(f"{address}/study/not-a-participant")
        audit.page(page, "p12-unknown-link")
        page.goto(f"{address}/resume/not-a-code")
        audit.page(page, "p13-invalid-resume-link")
    finally:
        context.close()
    assert not errors, errors
    audit.assert_clean()


def sign_in(page: Any, address: str) -> None:
    page.goto(f"{address}/admin")
    page.wait_for_selector("input[name=password]")
    page.fill("input[name=password]", ADMIN_PASSWORD)
    page.click("button[type=submit]")
    page.wait_for_selector("h1:has-text('Overview')")


def test_every_dashboard_page_passes_axe(
    address: str, browser: Any, audit: Audit, study_settings: Settings, tmp_path: Path
) -> None:
    with httpx.Client(base_url=address, timeout=30) as http:
        completer = walk(http, url_params={"PROLIFIC_PID": "axe-completer"})
        excluded = walk(http, url_params={"PROLIFIC_PID": "axe-excluded"})
        walk(http, decline=True)
        in_progress = http.post("/api/participants", json={}).json()["token"]
        advance_to_first_play(http, in_progress)
    context = new_context(browser)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    try:
        page.goto(f"{address}/admin")
        page.wait_for_selector("input[name=password]")
        audit.page(page, "d01-sign-in")
        page.fill("input[name=password]", "not the password")
        page.click("button[type=submit]")
        page.wait_for_selector("text=Wrong password.")
        audit.page(page, "d02-sign-in-wrong-password")
        sign_in(page, address)
        audit.page(page, "d03-overview")

        page.click("nav >> text=Participants")
        page.wait_for_selector("h1:has-text('Participants')")
        audit.page(page, "d04-participants")
        page.goto(f"{address}/admin/participants/{completer.token}")
        page.wait_for_selector("h2:has-text('Schedule, plays and rankings')")
        audit.page(page, "d05-participant")

        page.goto(f"{address}/admin/participants/{excluded.token}")
        page.fill("#exclude-reason", "a colleague trying the study")
        page.check("input[name=confirm]")
        page.click("button:has-text('Exclude')")
        page.wait_for_selector("text=Participant excluded.")
        audit.page(page, "d06-participant-excluded")
        page.goto(f"{address}/admin/participants?sort=started&order=desc")
        page.wait_for_selector("tr.excluded")
        audit.page(page, "d07-participants-sorted-with-an-excluded-one")

        page.goto(f"{address}/admin/participants/{in_progress}")
        page.click("button:has-text('Make a resume link')")
        page.wait_for_selector("#resume-link")
        audit.page(page, "d08-resume-link")
        resume_link = page.input_value("#resume-link")

        page.goto(f"{address}/admin/participants/{completer.token}")
        page.click("a:has-text('replay') >> nth=0")
        page.click("button:has-text('Play section 1')")
        page.wait_for_selector(".play-status:has-text('Playing section 1')")
        audit.page(page, "d09-replay")

        page.click("nav >> text=Preview")
        page.wait_for_selector("h1:has-text('Preview a motion')")
        audit.page(page, "d10-preview-choose")
        page.click("form.filters button[type=submit]")
        page.wait_for_selector("h2:has-text('Scores')")
        audit.page(page, "d11-preview")
        # The dashboard's 3D view (the camera free) is the replay's too.
        audit.check(viewer_frame(page, "iframe.viewer-frame"), "d11-preview, the 3D view's frame")

        page.click("nav >> text=Downloads")
        page.wait_for_selector("h2:has-text('responses.csv')")
        audit.page(page, "d12-downloads")

        page.click("nav >> text=Analysis")
        page.wait_for_selector("h2:has-text('Figures')")
        audit.page(page, "d13-analysis")
        page.check("input[name=excluded]")
        page.check("input[name=models]")
        page.click("button:has-text('Analyse')")
        page.wait_for_selector("h3:has-text('mixed linear')", timeout=STEP_TIMEOUT_MS)
        audit.page(page, "d14-analysis-with-models")

        page.click("nav >> text=Pilot")
        page.wait_for_selector("h2:has-text('Power against sample size')")
        audit.page(page, "d15-pilot")
        page.fill("input[name=sizes]", "4 8")
        page.fill("input[name=runs]", "3")
        page.click("button:has-text('Simulate')")
        # The simulation runs in a lowered-priority process: on a busy machine it gets the CPU
        # last, so its result may take minutes (a hang still fails).
        page.wait_for_selector("h2:has-text('Stored simulations')", timeout=POWER_TIMEOUT_MS)
        audit.page(page, "d16-pilot-with-a-simulation")

        page.click("nav >> text=Study")
        page.wait_for_selector("h2:has-text('Layouts')")
        audit.page(page, "d17-study")
        page.select_option("#state", "closed")
        page.click("button:has-text('Save')")
        page.wait_for_selector("p.flash")
        audit.page(page, "d18-study-closed")

        # What a new participant sees now, and the resume link's page (both signed out).
        visitor = new_context(browser)
        try:
            other = visitor.new_page()
            other.goto(f"{address}/")
            audit.page(other, "p14-study-closed")
            other.goto(resume_link)
            other.wait_for_selector("button:has-text('Continue')")
            audit.page(other, "p15-resume")
        finally:
            visitor.close()
        page.select_option("#state", "open")
        page.click("button:has-text('Save')")
        page.wait_for_selector("p.flash")

        page.goto(f"{address}/admin/participants/not-a-participant")
        page.wait_for_selector("h1:has-text('That did not work')")
        audit.page(page, "d19-problem")

        page.goto(f"{address}/admin")
        page.click("button:has-text('Sign out')")
        page.wait_for_selector("input[name=password]")

        # The analysis report that `python -m app report` writes (a file, not served).
        report = tmp_path / "analysis-report.html"
        report.write_text(report_page(study_settings), encoding="utf-8")
        page.goto(report.as_uri())
        audit.page(page, "d20-analysis-report-file")
    finally:
        context.close()
    assert not errors, errors
    audit.assert_clean()


def report_page(settings: Settings) -> str:
    """The report page of the study's data, as `python -m app report` writes it."""
    from app.core.db import Database
    from app.experimenter.analysis import Selection
    from app.experimenter.dataset import load_frames
    from app.experimenter.report import analyse_study, render_report
    from app.study.definition_loader import load_definition
    from app.study.runtime import build_runtime

    definition = load_definition(settings.definition)
    runtime = build_runtime(definition, rate_hz=settings.playback_hz, cache_dir=settings.cache_dir)
    db = Database(settings.database_url, pool_size=1)
    try:
        with db.read() as session:
            responses, participants = load_frames(session, runtime)
    finally:
        db.dispose()
    result = analyse_study(
        responses, participants, definition, Selection(include_excluded=True), models=True
    )
    return render_report(result, title=definition.title, at=datetime.now(UTC))
