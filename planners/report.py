"""Compare planners without people: clutteredness of layouts, legibility and observer guesses.

``study_report`` plans (or reads from the cache) every target of each layout with each planner
and scores the timed trajectories: Dragan et al.'s legibility (f(t) = T - t) and the
point-position observer's rank of the true target at every section cut (1 = guessed first).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planners.clutter import CLUTTER_VARIANTS, clutteredness
from planners.layouts import Layout
from planners.legibility import legibility, point_position_ranking
from planners.motions import PLANNERS, Motion, MotionRequest, Timing, study_motions


@dataclass(frozen=True)
class MotionScore:
    """Scores of one planned motion."""

    layout: str
    target_id: int
    planner: str
    legibility: float
    observer_ranks: tuple[int, ...]  # rank of the true target at each section cut
    duration: float  # s
    workspace_shift: float  # m


def score_motion(motion: Motion) -> MotionScore:
    """Legibility and the observer's rank of the target at each cut of one motion."""
    layout, trajectory = motion.request.layout, motion.trajectory
    goals = layout.positions
    target = layout.ids.index(motion.request.target_id)
    ranks = []
    for cut in trajectory.cuts:
        order = point_position_ranking(trajectory.p_base_gripper[cut.index], goals)
        ranks.append(int(np.flatnonzero(order == target)[0]) + 1)
    return MotionScore(
        layout=layout.name,
        target_id=motion.request.target_id,
        planner=motion.request.planner,
        legibility=legibility(trajectory.p_base_gripper, goals, target, times=trajectory.t),
        observer_ranks=tuple(ranks),
        duration=trajectory.duration,
        workspace_shift=motion.workspace_shift,
    )


def study_report(
    layouts: Sequence[Layout],
    *,
    planners: Sequence[str] = tuple(PLANNERS),
    cache_dir: str | os.PathLike[str],
    timing: Timing | None = None,
) -> list[MotionScore]:
    """Scores of every (layout target, planner) motion."""
    requests = [
        MotionRequest(layout, target, planner)
        for layout in layouts
        for target in layout.targets
        for planner in planners
    ]
    motions = study_motions(requests, cache_dir=cache_dir, timing=timing)
    return [score_motion(m) for m in motions]


def format_report(layouts: Sequence[Layout], scores: Sequence[MotionScore]) -> str:
    """Plain-text tables: xi per variant, then mean scores per layout and planner."""
    lines = [
        "clutteredness xi",
        f"  {'layout':<18}" + "".join(f"{v:>10}" for v in CLUTTER_VARIANTS),
    ]
    for layout in layouts:
        values = "".join(
            f"{clutteredness(layout.positions, variant=v):>10.4f}" for v in CLUTTER_VARIANTS
        )
        lines.append(f"  {layout.name:<18}{values}")
    lines += [
        "",
        "per planner, mean over the layout's targets",
        f"  {'layout':<18}{'planner':<17}{'legibility':>11}{'top-1 at cuts':>16}"
        f"{'rank at cuts':>15}{'duration s':>11}{'shift cm':>9}",
    ]
    groups: dict[tuple[str, str], list[MotionScore]] = {}
    for score in scores:
        groups.setdefault((score.layout, score.planner), []).append(score)
    for (layout_name, planner), group in groups.items():
        ranks = np.array([s.observer_ranks for s in group], dtype=float)
        top1 = " ".join(f"{v:.2f}" for v in (ranks == 1).mean(axis=0))
        mean_rank = " ".join(f"{v:.2f}" for v in ranks.mean(axis=0))
        lines.append(
            f"  {layout_name:<18}{planner:<17}"
            f"{np.mean([s.legibility for s in group]):>11.3f}{top1:>16}{mean_rank:>15}"
            f"{np.mean([s.duration for s in group]):>11.2f}"
            f"{100 * max(s.workspace_shift for s in group):>9.1f}"
        )
    return "\n".join(lines)


__all__ = ["MotionScore", "format_report", "score_motion", "study_report"]
