"""The README's dashboard screenshots: the paper's study with a synthetic crowd of 400 people.

Starts `python -m app serve` on a scratch database filled by tests/support/population.py (their
rankings are random draws, so the pictures show the dashboard, not results), signs in in
Debian's Chromium and saves docs/dashboard-overview.png, docs/dashboard-participant.png,
docs/dashboard-analysis.png and docs/dashboard-pilot.png (a power simulation run from the page).

    .venv/bin/python docs/screenshots.py
"""

from __future__ import annotations

import re
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from playwright.sync_api import sync_playwright  # noqa: E402

from app.core.db import Database  # noqa: E402
from app.core.migrate import upgrade_to_head  # noqa: E402
from app.models import utcnow  # noqa: E402
from app.simulate.server import ServerProcess  # noqa: E402
from app.study.definition_loader import load_definition  # noqa: E402
from app.study.runtime import build_runtime  # noqa: E402
from tests.support.chromium import CHROMIUM, CHROMIUM_ARGS  # noqa: E402
from tests.support.population import populate  # noqa: E402

PEOPLE = 400
PASSWORD = "screenshots"
VIEWPORT = {"width": 1400, "height": 900}


def main() -> int:
    cache = ROOT / "data" / "cache"
    runtime = build_runtime(load_definition(None), rate_hz=30.0, cache_dir=cache)
    with tempfile.TemporaryDirectory(prefix="screenshots-") as scratch:
        url = f"sqlite:///{Path(scratch) / 'study.db'}"
        upgrade_to_head(url)
        db = Database(url, pool_size=1)
        populate(db, runtime, PEOPLE, now=utcnow(), kind="live", seed=3)
        db.dispose()
        env = {
            "STUDY_DATABASE_URL": url,
            "STUDY_CACHE_DIR": str(cache),
            "STUDY_ADMIN_PASSWORD": PASSWORD,
            "STUDY_VIEWER_ENABLED": "false",
        }
        with ServerProcess(env) as server, sync_playwright() as p:
            browser = p.chromium.launch(
                executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS
            )
            page = browser.new_page(viewport=VIEWPORT)
            page.goto(f"{server.base_url}/admin")
            page.fill("input[name=password]", PASSWORD)
            page.click("button[type=submit]")
            page.wait_for_selector("h2:has-text('Funnel')")
            page.screenshot(path=str(ROOT / "docs" / "dashboard-overview.png"), full_page=True)
            page.goto(f"{server.base_url}/admin/participants?status=completed&per_page=25")
            link = page.locator("table.participants tbody a").first.get_attribute("href")
            assert link and re.fullmatch(r"/admin/participants/[\w-]+", link), link
            page.goto(f"{server.base_url}{link}")
            page.wait_for_selector("h2:has-text('Schedule, plays and rankings')")
            page.screenshot(  # the facts, answers and the first trials' rankings
                path=str(ROOT / "docs" / "dashboard-participant.png"),
                full_page=True,
                clip={"x": 0, "y": 0, "width": VIEWPORT["width"], "height": 1500},
            )
            page.goto(f"{server.base_url}/admin/analysis?models=1", timeout=600_000)
            page.wait_for_selector("h2:has-text('Figures')")
            page.wait_for_timeout(5000)  # the figures come from their own requests
            page.screenshot(path=str(ROOT / "docs" / "dashboard-analysis.png"), full_page=True)
            page.goto(f"{server.base_url}/admin/pilot")
            page.click("button:has-text('Simulate')")  # the default sizes, 200 studies each
            page.wait_for_selector("h2:has-text('Simulation 1:')", timeout=600_000)
            page.wait_for_timeout(3000)  # the figure comes from its own request
            page.screenshot(path=str(ROOT / "docs" / "dashboard-pilot.png"), full_page=True)
            browser.close()
    print("wrote docs/dashboard-overview.png, -participant.png, -analysis.png and -pilot.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
