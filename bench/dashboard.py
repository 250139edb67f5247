"""Dashboard benchmark: render times of the experimenter's pages with thousands of participants.

Fills a fresh database with a synthetic population (tests/support/population.py: every state,
schedules as assigned, plays, rankings, answers, events), starts `python -m app serve` on it,
signs in like a browser and times each page over TCP (median and slowest of several fetches).

    .venv/bin/python bench/dashboard.py [--participants 5000] [--databases sqlite postgresql]
        [--repeat 10]

PostgreSQL needs STUDY_BENCH_POSTGRES_URL (or STUDY_TEST_POSTGRES_URL); its database is emptied.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Run as a script, this file's folder comes first on the path, where bench/http.py would hide
# the standard library's `http`.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
sys.path.insert(0, str(ROOT))

import argparse  # noqa: E402
import re  # noqa: E402
import statistics  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import httpx  # noqa: E402

from app.core.db import Database  # noqa: E402
from app.models import utcnow  # noqa: E402
from app.simulate.server import ServerProcess  # noqa: E402
from app.study.definition_loader import load_definition  # noqa: E402
from app.study.runtime import build_runtime  # noqa: E402
from bench.scratch_db import fresh_database  # noqa: E402
from tests.support.population import populate  # noqa: E402

PASSWORD = "bench"
GOAL_MS = 500.0  # a page an experimenter waits for


def sign_in(http: httpx.Client) -> None:
    form = http.get("/admin/login").text
    token = re.search(r'name="login_token" value="([^"]+)"', form)
    assert token, "no sign-in form"
    response = http.post(
        "/admin/login",
        data={"password": PASSWORD, "next": "/admin", "login_token": token.group(1)},
    )
    assert response.status_code == 200 and "Funnel" in response.text, response.status_code


def timed(http: httpx.Client, path: str, repeat: int) -> tuple[float, float, int]:
    """(median ms, slowest ms, bytes) of fetching a page `repeat` times."""
    times, size = [], 0
    for _ in range(repeat):
        start = time.perf_counter()
        response = http.get(path)
        times.append((time.perf_counter() - start) * 1000)
        assert response.status_code == 200, (path, response.status_code, response.text[:300])
        size = len(response.content)
    return statistics.median(times), max(times), size


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--participants", type=int, default=5000)
    parser.add_argument("--databases", nargs="+", default=["sqlite", "postgresql"])
    parser.add_argument("--repeat", type=int, default=10)
    args = parser.parse_args()
    cache = ROOT / "data" / "cache"
    definition = load_definition(None)
    runtime = build_runtime(definition, rate_hz=30.0, cache_dir=cache)
    print(f"{args.participants} participants; each page fetched {args.repeat} times; "
          f"goal: every page under {GOAL_MS:.0f} ms\n")  # fmt: skip
    header = f"{'database':<11}{'page':<44}{'median':>9}{'slowest':>9}{'size':>10}"
    print(header)
    print("-" * len(header))
    with tempfile.TemporaryDirectory(prefix="bench-dashboard-") as scratch:
        for kind in args.databases:
            url = fresh_database(kind, Path(scratch) / "dashboard.db")
            if url is None:
                print(f"{kind:<11}skipped: set STUDY_BENCH_POSTGRES_URL")
                continue
            db = Database(url, pool_size=2)
            start = time.perf_counter()
            made = populate(db, runtime, args.participants, now=utcnow(), kind="live")
            db.dispose()
            print(
                f"{kind:<11}(population: {made.rows} rows in {time.perf_counter() - start:.0f} s)"
            )
            env = {
                "STUDY_DATABASE_URL": url,
                "STUDY_CACHE_DIR": str(cache),
                "STUDY_ADMIN_PASSWORD": PASSWORD,
                "STUDY_VIEWER_ENABLED": "false",
            }
            with (
                ServerProcess(env) as server,
                httpx.Client(base_url=server.base_url, timeout=60, follow_redirects=True) as http,
            ):
                sign_in(http)
                first = re.search(
                    r'href="/admin/participants/([^"?/]+)"', http.get("/admin/participants").text
                )
                assert first, "no participant listed"
                pages = [
                    "/admin",
                    "/admin/participants",
                    "/admin/participants?sort=duration&order=desc",
                    "/admin/participants?status=in_progress&per_page=500",
                    "/admin/participants?search=sim0042",
                    f"/admin/participants/{first.group(1)}",
                    "/admin/study",
                    "/api/admin/overview",
                ]
                start = time.perf_counter()
                cold = http.get("/admin/analysis")
                assert cold.status_code == 200, cold.text[:300]
                cold_ms = (time.perf_counter() - start) * 1000
                print(
                    f"{kind:<11}{'/admin/analysis (first: computes)':<44}{cold_ms:>7.0f}ms",
                    flush=True,
                )
                pages.append("/admin/analysis")  # then kept until the data change
                for path in pages:
                    median, slowest, size = timed(http, path, args.repeat)
                    flag = "" if slowest < GOAL_MS else "  (over the goal)"
                    shown = path if len(path) < 43 else path[:40] + "..."
                    print(f"{kind:<11}{shown:<44}{median:>7.0f}ms{slowest:>7.0f}ms"
                          f"{size / 1000:>8.0f}kB{flag}", flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
