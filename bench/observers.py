"""Simulated participants per second over the default study, and what they guess.

The default study's 31 motions (app/study/default.toml, read as data: 30 motions and the practice
motion, 2 rankings each), planned once (cached in data/cache like the server's), each block seen
through its own camera. Goal: at least 1000 simulated participants per second (a power
simulation of the default study).

    .venv/bin/python bench/observers.py
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as `python -m app` and `python -m planners`

import sys  # noqa: E402
import time  # noqa: E402
import tomllib  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path[:] = [
    p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent
]  # bench/planners.py would hide the planners package
sys.path.insert(0, str(ROOT))

from planners import (  # noqa: E402
    BASE_HEIGHT_IN_WORLD,
    MotionRequest,
    ObserverCamera,
    ObserverParams,
    load_layout,
    seen_motion,
    simulate_rankings,
    study_motions,
    top1_correct,
)

DEFINITION = ROOT / "app" / "study" / "default.toml"
CACHE_DIR = ROOT / "data" / "cache"
GOAL_PER_S = 1000.0
N_PARTICIPANTS = 10_000
REPEATS = 3
SEED = 0


def default_study() -> tuple[list[MotionRequest], list[ObserverCamera], list[str]]:
    """Requests, cameras (base frame) and block names of the default study, practice last."""
    study = tomllib.loads(DEFINITION.read_text(encoding="utf-8"))
    planners = study["study"]["planners"]
    requests, cameras, blocks = [], [], []
    by_name = {}
    for block in study["blocks"]:
        layout = load_layout(block["layout"])
        view = block["viewer"]
        position = np.subtract(view["camera_position"], (0.0, 0.0, BASE_HEIGHT_IN_WORLD))
        look_at = np.subtract(view["camera_look_at"], (0.0, 0.0, BASE_HEIGHT_IN_WORLD))
        camera = ObserverCamera(position=position, look_at=look_at)
        by_name[block["name"]] = (layout, camera)
        for target in block.get("targets", layout.targets):
            for planner in planners:
                requests.append(MotionRequest(layout, target, planner))
                cameras.append(camera)
                blocks.append(block["name"])
    practice = study["practice"]
    layout, camera = by_name[practice["block"]]
    requests.append(MotionRequest(layout, practice["target"], practice["planner"]))
    cameras.append(camera)
    blocks.append("practice")
    return requests, cameras, blocks


def main() -> None:
    requests, cameras, blocks = default_study()
    started = time.perf_counter()
    motions = study_motions(requests, cache_dir=CACHE_DIR, progress=None)
    print(f"{len(motions)} motions of the default study in {time.perf_counter() - started:.2f} s")
    seen = [seen_motion(m, camera=c) for m, c in zip(motions, cameras, strict=True)]
    n_rankings = sum(len(s.paths) for s in seen)

    print(
        f"\n{'observer':<28}{'participants/s':>16}{'rankings/s':>14}{'x goal':>8}"
        f"   ({N_PARTICIPANTS} participants, best of {REPEATS})"
    )
    variants = [
        ObserverParams(),
        ObserverParams(view="camera"),
        ObserverParams(model="point_position"),
    ]
    results = {}
    for params in variants:
        best = float("inf")
        for repeat in range(REPEATS):
            rng = np.random.default_rng(SEED + repeat)
            t0 = time.perf_counter()
            ranks = simulate_rankings(seen, params, N_PARTICIPANTS, rng)
            best = min(best, time.perf_counter() - t0)
        results[params] = ranks
        rate = N_PARTICIPANTS / best
        name = f"{params.model} ({params.view})"
        print(f"{name:<28}{rate:>16,.0f}{rate * n_rankings:>14,.0f}{rate / GOAL_PER_S:>7.1f}x")

    print("\nsimulated top-1 accuracy (default parameters), after section 1 / section 2")
    heads = "".join(f"{p.model + ' ' + p.view:>26}" for p in results)
    print(f"{'block':<14}{'planner':<18}{heads}")
    correct = {p: top1_correct(r, seen).mean(axis=0) for p, r in results.items()}  # (M, S)
    groups = sorted({(b, m.request.planner) for b, m in zip(blocks, motions, strict=True)})
    for block, planner in groups:
        rows = [
            i
            for i, (b, m) in enumerate(zip(blocks, motions, strict=True))
            if b == block and m.request.planner == planner
        ]
        cells = "".join(
            f"{f'{c[rows, 0].mean():.2f} / {c[rows, 1].mean():.2f}':>26}" for c in correct.values()
        )
        print(f"{block:<14}{planner:<18}{cells}")


if __name__ == "__main__":
    main()
