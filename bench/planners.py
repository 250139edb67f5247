"""Planner benchmark: time per path and per trajectory, IK throughput, full study cache (cold).

Goals: potential-field path under 5 ms, Bodden path under 1 s, the full study cache
(2 layouts, all targets, 3 planners, with IK) under 30 s cold on 2 cores.

    .venv/bin/python bench/planners.py
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as `python -m app` and `python -m planners`

import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path[:] = [
    p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent
]  # bench/http.py would hide the standard library's http
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planners import PLANNERS, Q_HOME_RIGHT, MotionRequest, load_baxter, load_layout  # noqa: E402
from planners.motions import Timing, compute_motion, plan_path, study_motions  # noqa: E402

GOALS_S = {"potential_field": 0.005, "bodden": 1.0}
CACHE_GOAL_S = 30.0
REPEATS = 5


def best_of(fn, repeats: int = REPEATS) -> float:  # type: ignore[no-untyped-def]
    times = []
    for _ in range(repeats):
        started = time.perf_counter()
        fn()
        times.append(time.perf_counter() - started)
    return min(times)


def main() -> None:
    baxter = load_baxter()
    start = baxter.fk(Q_HOME_RIGHT)[:3, 3]
    layouts = [load_layout("uncluttered-row"), load_layout("cluttered-tools")]
    print(
        f"{'layout':<17}{'planner':<30}{'path ms (mean/max)':>20}"
        f"{'trajectory ms':>15}{'max/goal':>9}"
    )
    variants = [(p, {}) for p in PLANNERS] + [("potential_field", {"stall_step": 1e-6})]
    for layout in layouts:
        for planner, params in variants:
            path_times, full_times = [], []
            for target in layout.targets:
                request = MotionRequest(layout, target, planner, params)
                path_times.append(best_of(lambda r=request: plan_path(r, start=start)))
                full_times.append(
                    best_of(
                        lambda r=request: compute_motion(
                            r, baxter=baxter, q_start=Q_HOME_RIGHT, timing=Timing()
                        ),
                        repeats=2,
                    )
                )
            goal = GOALS_S.get(planner)
            ratio = f"{max(path_times) / goal:.2f}x" if goal else "-"
            name = planner + (" (stall 1e-6)" if params else "")
            print(
                f"{layout.name:<17}{name:<30}"
                f"{1000 * np.mean(path_times):>10.2f} /{1000 * max(path_times):>7.2f}"
                f"{1000 * np.mean(full_times):>15.1f}{ratio:>9}"
            )

    motions = study_motions(
        [MotionRequest(layouts[1], t, "bodden") for t in layouts[1].targets],
        cache_dir=tempfile.mkdtemp(),
        progress=None,
    )
    samples = sum(m.trajectory.n_samples for m in motions)
    R = baxter.fk(Q_HOME_RIGHT)[:3, :3]
    started = time.perf_counter()
    for m in motions:
        baxter.ik_path(m.trajectory.p_base_gripper, R, Q_HOME_RIGHT)
    elapsed = time.perf_counter() - started
    print(f"IK throughput along study trajectories: {samples / elapsed:,.0f} samples/s")

    requests = [
        MotionRequest(layout, t, p) for layout in layouts for t in layout.targets for p in PLANNERS
    ]
    with tempfile.TemporaryDirectory() as cache:
        started = time.perf_counter()
        study_motions(requests, cache_dir=cache, progress=None)
        cold = time.perf_counter() - started
        started = time.perf_counter()
        study_motions(requests, cache_dir=cache, progress=None)
        warm = time.perf_counter() - started
    print(
        f"full study cache, {len(requests)} motions with IK: cold {cold:.2f} s "
        f"({cold / CACHE_GOAL_S:.3f}x of the 30 s goal), warm {warm * 1000:.0f} ms"
    )


if __name__ == "__main__":
    main()
