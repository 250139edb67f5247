"""Design the 20-object cluttered layout by a seeded random search (a reproducible tool).

    python -m planners.design_layout [--seed 0] [--tries 4000] [--out layout.json]

The paper's 20-object layout is not published, so ``planners/layouts/cluttered_tools.json`` is
designed.  This search looks for object positions (the planners and their published parameters
stay as they are) such that

* there are 20 objects at z = ``OBJECT_Z`` on the table (``TABLE``, with ``TABLE_MARGIN``), at
  least ``MIN_SPACING`` apart (centre to centre), each within ``MIN_REACH`` .. ``MAX_REACH``
  (x-y distance) of the right shoulder's vertical axis: outside the zone where
  ``planners.motions.WORKSPACE_MIN_RADIUS`` would move waypoints, inside the arm's reach with
  the fixed downward gripper;
* the clutteredness (paper formula, on positions in metres: ``LAYOUT_UNIT``; its value is in m²)
  is ``XI_TARGET``: a candidate is scaled about its centroid to hit it (xi grows with the square
  of the scale), rounded to the millimetre, re-checked;
* every object is reachable: the straight-line motion from the home configuration to it
  plays (``planners.motions.compute_motion``: IK with the fixed downward gripper, no joint
  jump) without any waypoint moved by the workspace check;
* from the home gripper position, the potential field (published parameters, xi of the layout)
  converges for at least 10 objects, its motion plays and passes the validity check
  (``planners.validity``) with ``SEARCH_CLEARANCE`` to spare; so does Bodden et al.'s planner's
  motion to each chosen target (checked last: it is the slow one).

Each try samples positions with a seeded generator (dart throwing), so a seed and a try count
give the same layout on every machine.  Of the objects that pass, 10 targets are chosen by
farthest-point selection (spread over the layout), starting with the passing object closest to
the layout's centroid.  The printed JSON still needs the object names, colours and the
description; ``planners/layouts/cluttered_tools.json`` records the seed and try used.  The full
check (IK, timing, Bodden's planner, validity of the played trajectory) is
``python -m planners report``.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass

import numpy as np

from planners.baxter import OBJECT_SIZE, Q_HOME_RIGHT, TABLE, Baxter, load_baxter
from planners.clutter import clutteredness
from planners.layouts import LAYOUT_UNIT, Layout, SceneObject
from planners.motions import MotionRequest, Timing, compute_motion
from planners.potential_field import plan_potential_field_result
from planners.validity import GRIPPER_CLEARANCE_RADIUS

N_OBJECTS = 20
N_TARGETS = 10
OBJECT_Z = -0.15
XI_TARGET = 0.060  # m²: the paper's xi of its table, positions in metres (LAYOUT_UNIT)
MIN_SPACING = 0.09  # m, centre to centre: 4 cm between 5 cm objects
TABLE_MARGIN = 0.03  # m from the table edge to an object's centre
# Right shoulder's vertical axis in the base frame (Baxter.p_base_shoulder, x-y).
SHOULDER_XY = np.array([0.06402724, -0.25902738])
MIN_REACH = 0.38  # m
MAX_REACH = 0.75  # m (the arm reaches about 0.78 m at table height)
# The home gripper position (FK of Q_HOME_RIGHT).
HOME = np.array([0.22372189, -0.64654055, 0.07291994])
SEARCH_CLEARANCE = 0.01  # m beyond the gripper sphere (path polyline, first filter)
PLAYED_CLEARANCE = 0.005  # m beyond the gripper sphere (the played trajectory, final check)
# Objects left of this (y above it) near the robot need an elbow flip of the right arm on the
# straight reach from home (IK joint jumps found for y > -0.13 at x < 0.48).
Y_MAX = -0.14
SAMPLE_BOX = ((0.38, 0.84), (-0.98, Y_MAX))  # x and y ranges positions are drawn from
MAX_DARTS = 4000
XI_TOL = 0.004  # xi must stay within this of XI_TARGET (the paper's 0.06 +- 0.005)
XI_FIT_TOL = 0.002  # ... and start this close
XI_FIT_STEP = 0.03  # m, std of a move while fitting xi
XI_FIT_STEPS = 5000
MOVE_STEP = 0.02  # m, std of a move while hill-climbing
IMPROVE_STEPS = 300
N_PASSING_GOAL = 13  # objects that pass before the full check (it may reject a few)


@dataclass(frozen=True)
class Candidate:
    positions: np.ndarray  # (20, 3)
    xi: float
    passing: tuple[int, ...]  # indices of objects the potential field reaches cleanly
    targets: tuple[int, ...]  # indices of the chosen targets


def _feasible(xy: np.ndarray) -> bool:
    if np.any(xy[:, 1] > Y_MAX):
        return False
    r = np.linalg.norm(xy - SHOULDER_XY, axis=1)
    if np.any(r < MIN_REACH) or np.any(r > MAX_REACH):
        return False
    if np.any(xy[:, 0] < TABLE.x_min + TABLE_MARGIN) or np.any(
        xy[:, 0] > TABLE.x_max - TABLE_MARGIN
    ):
        return False
    if np.any(xy[:, 1] < TABLE.y_min + TABLE_MARGIN) or np.any(
        xy[:, 1] > TABLE.y_max - TABLE_MARGIN
    ):
        return False
    gaps = np.linalg.norm(xy[:, None] - xy[None], axis=2) + np.eye(len(xy))
    return bool(gaps.min() >= MIN_SPACING)


def _sample(rng: np.random.Generator) -> np.ndarray | None:
    points: list[np.ndarray] = []
    for _ in range(MAX_DARTS):
        p = np.array([rng.uniform(*SAMPLE_BOX[0]), rng.uniform(*SAMPLE_BOX[1])])
        if not _feasible(np.array([*points, p])):
            continue
        points.append(p)
        if len(points) == N_OBJECTS:
            return np.array(points)
    return None


def _box_clearance(points: np.ndarray, centres: np.ndarray) -> float:
    """Smallest distance from the points to the axis-aligned boxes (cubes) at the centres."""
    q = np.abs(points[:, None, :] - centres[None]) - OBJECT_SIZE / 2
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=2)
    inside = np.minimum(q.max(axis=2), 0.0)
    return float((outside + inside).min())


def _dense(path: np.ndarray, step: float = 0.004) -> np.ndarray:
    parts = [path[:1]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        parts.append(a + (np.arange(1, n + 1)[:, None] / n) * (b - a))
    return np.vstack(parts)


def passes(positions: np.ndarray, index: int, xi: float) -> bool:
    """The potential field converges to object ``index`` and its path clears the others."""
    others = np.delete(positions, index, axis=0)
    result = plan_potential_field_result(
        HOME, positions[index], others, xi=xi, on_unconverged="stop"
    )
    if not result.converged:
        return False
    # cubes bound cylinders, so this is conservative for both shapes
    clearance = _box_clearance(_dense(result.path), others) - GRIPPER_CLEARANCE_RADIUS
    return clearance >= SEARCH_CLEARANCE


def choose_targets(positions: np.ndarray, passing: list[int], n: int = N_TARGETS) -> list[int]:
    """Farthest-point selection among the passing objects, from the one nearest the centroid."""
    xy = positions[:, :2]
    centre = xy.mean(axis=0)
    chosen = [min(passing, key=lambda i: float(np.linalg.norm(xy[i] - centre)))]
    while len(chosen) < n:
        rest = [i for i in passing if i not in chosen]
        chosen.append(
            max(rest, key=lambda i: min(float(np.linalg.norm(xy[i] - xy[j])) for j in chosen))
        )
    return sorted(chosen)


REJECTIONS: dict[str, int] = {}  # why full checks failed (diagnostics, printed by search)
_REACHABLE: dict[tuple[float, float], bool] = {}


def _layout(positions: np.ndarray) -> Layout:
    objects = tuple(
        SceneObject(i + 1, f"o{i + 1}", "cube", "#000000", p) for i, p in enumerate(positions)
    )
    return Layout("candidate", "", objects)


def _count(reason: str) -> None:
    REJECTIONS[reason] = REJECTIONS.get(reason, 0) + 1


def _plays(layout: Layout, index: int, planner: str, baxter: Baxter, validate: bool) -> bool:
    """The motion plays (IK, no joint jump) and, if ``validate``, passes the validity check;
    else (the reachability check) it needs no workspace shift."""
    try:
        motion = compute_motion(
            MotionRequest(layout, index + 1, planner),
            baxter=baxter,
            q_start=Q_HOME_RIGHT,
            timing=Timing(),
        )
    except (ValueError, RuntimeError):
        _count(f"{planner}: IK or timing error")
        return False
    if not validate:
        return motion.workspace_shift == 0.0
    check = motion.validity()
    if not check.ok:
        _count(f"{planner}: {check.failures[0][:20]}")
    elif check.min_clearance < PLAYED_CLEARANCE:
        _count(f"{planner}: clearance below margin")
    return check.ok and check.min_clearance >= PLAYED_CLEARANCE


def reachable(xy: np.ndarray, baxter: Baxter) -> bool:
    """The straight reach from home to an object at ``xy`` plays without a workspace shift."""
    key = (round(float(xy[0]), 3), round(float(xy[1]), 3))
    if key not in _REACHABLE:
        layout = _layout(np.array([[key[0], key[1], OBJECT_Z]]))
        _REACHABLE[key] = _plays(layout, 0, "straight_line", baxter, validate=False)
    return _REACHABLE[key]


def _positions(xy: np.ndarray) -> np.ndarray:
    return np.c_[xy, np.full(len(xy), OBJECT_Z)]


def _n_passing(xy: np.ndarray) -> int:
    positions = _positions(xy)
    xi = clutteredness(positions, variant="paper", unit=LAYOUT_UNIT)
    return sum(passes(positions, i, xi) for i in range(len(positions)))


def _xi_ok(xy: np.ndarray) -> bool:
    return abs(clutteredness(xy, variant="paper", unit=LAYOUT_UNIT) - XI_TARGET) <= XI_TOL


def fit_xi(xy: np.ndarray, rng: np.random.Generator, steps: int = XI_FIT_STEPS) -> np.ndarray:
    """Move single objects (feasibly) until xi is within XI_FIT_TOL of XI_TARGET."""
    xy = xy.copy()
    error = abs(clutteredness(xy, variant="paper", unit=LAYOUT_UNIT) - XI_TARGET)
    for _ in range(steps):
        if error <= XI_FIT_TOL:
            break
        i = int(rng.integers(len(xy)))
        trial = xy.copy()
        trial[i] += rng.normal(0.0, XI_FIT_STEP, 2)
        if not _feasible(trial):
            continue
        trial_error = abs(clutteredness(trial, variant="paper", unit=LAYOUT_UNIT) - XI_TARGET)
        if trial_error < error:
            xy, error = trial, trial_error
    return xy


def improve(  # type: ignore[no-untyped-def]
    xy: np.ndarray, rng: np.random.Generator, steps: int, baxter: Baxter, stream=sys.stderr
) -> np.ndarray:
    """Hill-climb on the number of passing objects, moving one object at a time."""
    score = _n_passing(xy)
    for step in range(steps):
        if score >= N_PASSING_GOAL:
            break
        i = int(rng.integers(len(xy)))
        trial = xy.copy()
        trial[i] = np.round(trial[i] + rng.normal(0.0, MOVE_STEP, 2), 3)
        if not _feasible(trial) or not _xi_ok(trial) or not reachable(trial[i], baxter):
            continue
        trial_score = _n_passing(trial)
        if trial_score >= score:
            if trial_score > score:
                stream.write(f"  step {step}: {trial_score} objects pass\n")
            xy, score = trial, trial_score
    return xy


def evaluate(  # type: ignore[no-untyped-def]
    xy: np.ndarray, baxter: Baxter, *, bodden: bool = True, stream=sys.stderr
) -> Candidate | None:
    """Check a candidate (millimetre positions) fully; None when infeasible or out of reach."""
    if not _feasible(xy) or not _xi_ok(xy):
        return None
    if not all(reachable(p, baxter) for p in xy):
        return None
    positions = _positions(xy)
    xi = clutteredness(positions, variant="paper", unit=LAYOUT_UNIT)
    passing = [i for i in range(len(positions)) if passes(positions, i, xi)]
    layout = _layout(positions)
    passing = [i for i in passing if _plays(layout, i, "potential_field", baxter, True)]
    stream.write(f"  {len(passing)} potential-field motions play and are valid\n")
    while len(passing) >= N_TARGETS:
        targets = choose_targets(positions, passing)
        failed = [i for i in targets if bodden and not _plays(layout, i, "bodden", baxter, True)]
        stream.write(f"  Bodden fails for {len(failed)} of {len(targets)} targets\n")
        if not failed:
            return Candidate(positions, xi, tuple(passing), tuple(targets))
        passing = [i for i in passing if i not in failed]
    return Candidate(positions, xi, tuple(passing), ())


def search(  # type: ignore[no-untyped-def]
    seed: int, tries: int, stream=sys.stderr
) -> tuple[int, Candidate] | None:
    """The first try (0-based) of ``seed`` whose candidate has 10 targets, and that candidate.

    A try: dart-throw 20 feasible positions, fit xi (``fit_xi``), skip it unless every object
    is reachable, hill-climb on the number of objects the potential field reaches cleanly
    (``improve``, ``IMPROVE_STEPS`` moves), then the full check (``evaluate``).  Deterministic
    for a seed.
    """
    rng = np.random.default_rng(seed)
    baxter = load_baxter()
    for k in range(tries):
        xy = _sample(rng)
        if xy is None:
            continue
        xy = np.round(fit_xi(xy, rng), 3)
        if not _feasible(xy) or not _xi_ok(xy) or not all(reachable(p, baxter) for p in xy):
            continue
        stream.write(f"try {k}: {_n_passing(xy)} objects pass\n")
        xy = improve(xy, rng, IMPROVE_STEPS, baxter, stream)
        candidate = evaluate(xy, baxter, stream=stream)
        stream.write(f"  rejections so far: {REJECTIONS}\n")
        if candidate is not None and candidate.targets:
            return k, candidate
    return None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m planners.design_layout")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--tries", type=int, default=4000)
    args = parser.parse_args(argv)
    found = search(args.seed, args.tries)
    if found is None:
        print(f"no layout found in {args.tries} tries of seed {args.seed}", file=sys.stderr)
        return 1
    k, c = found
    print(
        json.dumps(
            {
                "seed": args.seed,
                "try": k,
                "xi": c.xi,
                "passing": [i + 1 for i in c.passing],
                "targets": [i + 1 for i in c.targets],
                "positions": [[float(v) for v in p] for p in c.positions],
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
