"""HTTP benchmark: a crowd of scripted participants walks the study against `python -m app serve`.

For each database and crowd size it starts a fresh server process (uvicorn over TCP, a new
database), lets N participants take the whole study at once exactly as the page does (state
polled every 400 ms while a section plays or a ranking is made; submissions at once), and
prints requests per second, 5xx, the p50/p99 of submissions (rankings and answers) and of state
reads, the server's CPU and the crowd's own (the scripted participants share the machine).

    .venv/bin/python bench/http.py [--participants 50 100 200] [--databases sqlite postgresql]
        [--speed 50] [--think 0] [--definition PATH] [--processes 1 2] [--proxy]

`--processes 2` runs two server processes on one PostgreSQL database behind Debian's nginx
with the repository's configuration (deploy/nginx-scale.conf, tests/support/proxy.py), each
participant always on the same process; the server CPU is the processes' sum, nginx's is
printed apart. `--proxy` puts nginx in front of a single process too (what the proxy costs).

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
import tempfile  # noqa: E402
import time  # noqa: E402

from app.simulate.crowd import CrowdReport, crowd  # noqa: E402
from app.simulate.server import ServerProcess  # noqa: E402
from bench.processes import (  # noqa: E402
    add_scale_options,
    check_scale_options,
    cpu_seconds,
    tree_cpu_seconds,
)
from bench.scratch_db import fresh_database  # noqa: E402
from tests.support.proxy import ProxyUnavailable, ScaledOut  # noqa: E402

GOAL_SUBMIT_P99_MS = 100.0


def run(
    database_url: str,
    n: int,
    *,
    speed: float,
    think: float,
    definition: str | None,
    cache: Path,
    processes: int = 1,
    proxy: bool = False,
) -> tuple[CrowdReport, float, float | None, float]:
    """One crowd; its report, the servers' CPU seconds, nginx's (None without it), the crowd's."""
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
    if processes == 1 and not proxy:
        with ServerProcess(env) as server:
            assert server.process is not None
            cpu_before = cpu_seconds(server.process.pid)
            crowd_before = time.process_time()
            _runs, report = crowd(server.base_url, n, think_s=think, deadline_s=3600)
            crowd_cpu = time.process_time() - crowd_before
            cpu = cpu_seconds(server.process.pid) - cpu_before
        return report, cpu, None, crowd_cpu
    with ScaledOut(env, processes) as scaled:
        pids = [s.process.pid for s in scaled.servers if s.process is not None]
        assert scaled.proxy.process is not None
        nginx = scaled.proxy.process.pid
        before, nginx_before = sum(map(cpu_seconds, pids)), tree_cpu_seconds(nginx)
        crowd_before = time.process_time()
        _runs, report = crowd(scaled.base_url, n, think_s=think, deadline_s=3600)
        crowd_cpu = time.process_time() - crowd_before
        cpu = sum(map(cpu_seconds, pids)) - before
        nginx_cpu = tree_cpu_seconds(nginx) - nginx_before
    return report, cpu, nginx_cpu, crowd_cpu


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--participants", type=int, nargs="+", default=[50, 100, 200])
    parser.add_argument("--databases", nargs="+", default=["sqlite", "postgresql"])
    parser.add_argument("--speed", type=float, default=50.0, help="STUDY_PLAYBACK_SPEED")
    parser.add_argument("--think", type=float, default=0.0, help="seconds before each answer")
    parser.add_argument("--definition", help="study definition (default: the paper's study)")
    add_scale_options(parser)
    args = parser.parse_args()
    unknown = set(args.databases) - {"sqlite", "postgresql"}
    if unknown:
        parser.error(f"unknown databases {sorted(unknown)}; use sqlite and/or postgresql")
    check_scale_options(parser, args)
    if any(n < 1 for n in args.participants):
        parser.error("--participants takes counts of at least 1")
    print(
        f"playback {args.speed:g}x, thinking {args.think:g} s, page polls every 0.4 s; "
        f"goal: submissions p99 under {GOAL_SUBMIT_P99_MS:.0f} ms at 200 participants\n"
    )
    header = (
        f"{'database':<11}{'procs':>6}{'people':>7}{'done':>6}{'seconds':>9}{'requests':>10}"
        f"{'req/s':>7}{'5xx':>5}{'lost':>6}{'submit p50':>12}{'p99':>7}{'state p50':>11}"
        f"{'p99':>7}{'server CPU':>12}{'nginx CPU':>11}{'crowd CPU':>11}"
    )
    print(header)
    print("-" * len(header))
    with tempfile.TemporaryDirectory(prefix="bench-http-") as scratch:
        cache = ROOT / "data" / "cache"
        for database in args.databases:
            for processes in args.processes:
                if processes > 1 and database == "sqlite":
                    print(
                        f"{database:<11}{processes:>6}  skipped: several processes need PostgreSQL"
                    )
                    continue
                for n in args.participants:
                    url = fresh_database(
                        database, Path(scratch) / f"study-{time.monotonic_ns()}.db"
                    )
                    if url is None:
                        print(f"{database:<11}skipped: set STUDY_BENCH_POSTGRES_URL")
                        break
                    try:
                        report, cpu, nginx_cpu, crowd_cpu = run(
                            url,
                            n,
                            speed=args.speed,
                            think=args.think,
                            definition=args.definition,
                            cache=cache,
                            processes=processes,
                            proxy=args.proxy,
                        )
                    except ProxyUnavailable as exc:
                        print(f"{database:<11}{processes:>6}  skipped: {exc}")
                        break
                    nginx = (
                        "-" if nginx_cpu is None else f"{100 * nginx_cpu / report.seconds:.0f} %"
                    )
                    print(
                        f"{database:<11}{processes:>6}{n:>7}{report.finished:>6}"
                        f"{report.seconds:>9.1f}{report.requests:>10}"
                        f"{report.requests_per_s:>7.0f}{report.status_5xx:>5}"
                        f"{report.no_response:>6}{report.submit_p50_ms:>10.0f}ms"
                        f"{report.submit_p99_ms:>5.0f}ms{report.state_p50_ms:>9.0f}ms"
                        f"{report.state_p99_ms:>5.0f}ms{100 * cpu / report.seconds:>10.0f} %"
                        f"{nginx:>11}{100 * crowd_cpu / report.seconds:>9.0f} %",
                        flush=True,
                    )
                    if report.errors:
                        print(f"  errors: {report.errors[:3]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
