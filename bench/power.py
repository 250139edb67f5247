"""Power-simulation benchmark: simulated participants per second of `power_curves`.

Runs the default study's power simulation in-process (the default sample sizes and runs, as
`python -m app power` and the Pilot page do) per observer and prints its time and rate against
the goal of 1000 simulated participants per second.

    .venv/bin/python bench/power.py [--runs 200] [--observers goal_inference random]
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

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as `python -m app`

from app.experimenter.power.options import DEFAULT_NS, DEFAULT_OBSERVER, OBSERVERS  # noqa: E402
from app.simulate.power import power_curves  # noqa: E402
from app.study.definition_loader import load_definition  # noqa: E402
from app.study.runtime import build_runtime  # noqa: E402

GOAL_PER_SECOND = 1000


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=200, help="simulated studies per n")
    parser.add_argument("--n", type=int, nargs="+", default=list(DEFAULT_NS))
    parser.add_argument(
        "--observers", nargs="+", choices=list(OBSERVERS), default=[DEFAULT_OBSERVER]
    )
    args = parser.parse_args()
    runtime = build_runtime(load_definition(), rate_hz=30.0, cache_dir=ROOT / "data" / "cache")
    print(f"{'observer':<24}{'participants':>13}{'seconds':>9}{'per second':>12}{'x goal':>8}")
    for observer in args.observers:
        result = power_curves(runtime, ns=args.n, runs=args.runs, seed=0, observer=observer)
        rate = result.participants_per_second
        print(
            f"{observer:<24}{result.simulated:>13}{result.seconds:>9.1f}{rate:>12.0f}"
            f"{rate / GOAL_PER_SECOND:>8.1f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
