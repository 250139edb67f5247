"""HTTP benchmark: a crowd of scripted participants walks the study against `python -m app serve`.

For each database and crowd size it starts a fresh server process (uvicorn over TCP, a new
database), lets N participants take the whole study at once exactly as the page does (state
polled every 400 ms while a section plays or a ranking is made; submissions at once), and
prints requests per second, 5xx, the p50/p99 of submissions (rankings and answers) and of state
reads, and the server's CPU.

    .venv/bin/python bench/http.py [--participants 50 100 200] [--databases sqlite postgresql]
        [--speed 50] [--think 0] [--definition PATH]

The default (playback 50x, no thinking time) is the measurement of the reliability issue: far
more requests per participant than people make. `--speed 1 --think 4` is closer to a real crowd.
PostgreSQL needs STUDY_BENCH_POSTGRES_URL (or STUDY_TEST_POSTGRES_URL); its database is emptied.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Run as a script, this file's folder comes first on the path and its name would hide the
# standard library's `http` from every module imported after it.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
sys.path.insert(0, str(ROOT))

import argparse  # noqa: E402
import os  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

from app.simulate.crowd import CrowdReport, crowd  # noqa: E402
from app.simulate.server import ServerProcess  # noqa: E402
from bench.scratch_db import fresh_database  # noqa: E402

GOAL_SUBMIT_P99_MS = 100.0


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run(
    database_url: str, n: int, *, speed: float, think: float, definition: str | None, cache: Path
) -> tuple[CrowdReport, float]:
    env = {
        "STUDY_DATABASE_URL": database_url,
        "STUDY_CACHE_DIR": str(cache),
        "STUDY_ADMIN_PASSWORD": "bench",
        "STUDY_PLAYBACK_SPEED": str(speed),
        "STUDY_REQUIRE_VIEWER": "false",
        "STUDY_VIEWER_ENABLED": "false",
        "STUDY_ENROL_RATE_PER_MINUTE": "0",  # the whole crowd comes from 127.0.0.1
    }
    if definition:
        env["STUDY_DEFINITION"] = definition
    with ServerProcess(env) as server:
        assert server.process is not None
        cpu_before = cpu_seconds(server.process.pid)
        _runs, report = crowd(server.base_url, n, think_s=think, deadline_s=3600)
        cpu = cpu_seconds(server.process.pid) - cpu_before
    return report, cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--participants", type=int, nargs="+", default=[50, 100, 200])
    parser.add_argument("--databases", nargs="+", default=["sqlite", "postgresql"])
    parser.add_argument("--speed", type=float, default=50.0, help="STUDY_PLAYBACK_SPEED")
    parser.add_argument("--think", type=float, default=0.0, help="seconds before each answer")
    parser.add_argument("--definition", help="study definition (default: the paper's study)")
    args = parser.parse_args()
    unknown = set(args.databases) - {"sqlite", "postgresql"}
    if unknown:
        parser.error(f"unknown databases {sorted(unknown)}; use sqlite and/or postgresql")
    print(
        f"playback {args.speed:g}x, thinking {args.think:g} s, page polls every 0.4 s; "
        f"goal: submissions p99 under {GOAL_SUBMIT_P99_MS:.0f} ms at 200 participants\n"
    )
    header = (
        f"{'database':<11}{'people':>7}{'done':>6}{'seconds':>9}{'requests':>10}{'req/s':>7}"
        f"{'5xx':>5}{'lost':>6}{'submit p50':>12}{'p99':>7}{'state p50':>11}{'p99':>7}"
        f"{'server CPU':>12}"
    )
    print(header)
    print("-" * len(header))
    with tempfile.TemporaryDirectory(prefix="bench-http-") as scratch:
        cache = ROOT / "data" / "cache"
        for database in args.databases:
            for n in args.participants:
                url = fresh_database(database, Path(scratch) / f"study-{time.monotonic_ns()}.db")
                if url is None:
                    print(f"{database:<11}skipped: set STUDY_BENCH_POSTGRES_URL")
                    break
                report, cpu = run(
                    url,
                    n,
                    speed=args.speed,
                    think=args.think,
                    definition=args.definition,
                    cache=cache,
                )
                print(
                    f"{database:<11}{n:>7}{report.finished:>6}{report.seconds:>9.1f}"
                    f"{report.requests:>10}{report.requests_per_s:>7.0f}{report.status_5xx:>5}"
                    f"{report.no_response:>6}{report.submit_p50_ms:>10.0f}ms"
                    f"{report.submit_p99_ms:>5.0f}ms{report.state_p50_ms:>9.0f}ms"
                    f"{report.state_p99_ms:>5.0f}ms{100 * cpu / report.seconds:>10.0f} %",
                    flush=True,
                )
                if report.errors:
                    print(f"  errors: {report.errors[:3]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
