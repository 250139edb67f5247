"""Export benchmark: time and peak memory of `python -m app export` with thousands of people.

Fills a fresh database with a synthetic population (tests/support/population.py), then runs the
export command as a separate process and reads its peak resident memory from the kernel; the
dashboard's zip is the same export plus compression.

    .venv/bin/python bench/export.py [--participants 1000 5000] [--databases sqlite postgresql]

PostgreSQL needs STUDY_BENCH_POSTGRES_URL (or STUDY_TEST_POSTGRES_URL); its database is emptied.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# Run as a script, this file's folder comes first on the path, where bench/http.py and
# bench/planners.py would hide the standard library's http and the planners package.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
sys.path.insert(0, str(ROOT))

import argparse  # noqa: E402
import os  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

from app.core.db import Database  # noqa: E402
from app.experimenter.export import zip_folder  # noqa: E402
from app.models import utcnow  # noqa: E402
from app.study.definition_loader import load_definition  # noqa: E402
from app.study.runtime import build_runtime  # noqa: E402
from bench.scratch_db import fresh_database  # noqa: E402
from tests.support.population import populate  # noqa: E402

# Peak memory of the export process, measured by the kernel, printed by a wrapper.
MEASURE = (
    "import resource, runpy, sys; sys.argv = ['app'] + sys.argv[1:]; "
    "code = 0\n"
    "try:\n    runpy.run_module('app', run_name='__main__')\n"
    "except SystemExit as exit:\n    code = exit.code or 0\n"
    "print('PEAK_KB', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)\n"
    "sys.exit(code)"
)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--participants", type=int, nargs="+", default=[1000, 5000])
    parser.add_argument("--databases", nargs="+", default=["sqlite", "postgresql"])
    args = parser.parse_args()
    cache = ROOT / "data" / "cache"
    runtime = build_runtime(load_definition(None), rate_hz=30.0, cache_dir=cache)
    header = (
        f"{'database':<11}{'people':>7}{'rows in db':>12}{'export':>9}{'peak memory':>13}"
        f"{'files':>9}{'zip':>9}{'zip time':>10}"
    )
    print(header)
    print("-" * len(header))
    with tempfile.TemporaryDirectory(prefix="bench-export-") as scratch_name:
        scratch = Path(scratch_name)
        for kind in args.databases:
            for n in args.participants:
                url = fresh_database(kind, scratch / f"export-{n}.db")
                if url is None:
                    print(f"{kind:<11}skipped: set STUDY_BENCH_POSTGRES_URL")
                    break
                db = Database(url, pool_size=2)
                made = populate(db, runtime, n, now=utcnow(), kind="live")
                db.dispose()
                out = scratch / f"out-{kind}-{n}"
                env = {**os.environ, "STUDY_DATABASE_URL": url, "STUDY_CACHE_DIR": str(cache)}
                start = time.perf_counter()
                done = subprocess.run(
                    [sys.executable, "-c", MEASURE, "export", "--out", str(out)],
                    env=env,
                    cwd=ROOT,
                    capture_output=True,
                    text=True,
                )
                seconds = time.perf_counter() - start
                if done.returncode != 0:
                    print(f"{kind:<11}{n:>7} export failed: {done.stderr[-500:]}")
                    continue
                peak_kb = int(done.stderr.rsplit("PEAK_KB", 1)[1].split()[0])
                size = sum(p.stat().st_size for p in out.iterdir())
                start = time.perf_counter()
                archive = zip_folder(out, scratch / f"{kind}-{n}.zip")
                zip_s = time.perf_counter() - start
                print(
                    f"{kind:<11}{n:>7}{made.rows:>12}{seconds:>8.1f}s{peak_kb / 1024:>10.0f} MB"
                    f"{size / 1e6:>7.0f}MB{archive.stat().st_size / 1e6:>7.0f}MB{zip_s:>9.1f}s",
                    flush=True,
                )
    return 0


if __name__ == "__main__":
    sys.exit(main())
