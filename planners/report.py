"""Compare planners without people: clutteredness of layouts, legibility and observer guesses.

``study_report`` plans (or reads from the cache) every target of each layout with each planner
and scores the timed trajectories: Dragan et al.'s legibility (f(t) = T - t) and the
point-position observer's rank of the true target at every section cut (1 = guessed first).
Each motion also gets the validity check (``planners.validity``: convergence, clearance of the
gripper sphere to the other objects, end error), its section cuts as fractions of the time and
of the path length, and the duration of every section; ``format_report`` lists them per motion.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planners.clutter import CLUTTER_UNITS, CLUTTER_VARIANTS, clutteredness
from planners.layouts import LAYOUT_UNIT, Layout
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
    converged: bool | None = None  # potential field only
    min_clearance: float = float("inf")  # m, gripper sphere to the nearest non-target object
    closest_object: str | None = None  # its label
    end_error: float = 0.0  # m
    cut_time_fractions: tuple[float, ...] = ()
    cut_arc_fractions: tuple[float, ...] = ()
    section_durations: tuple[float, ...] = ()  # s, one per section
    target_label: str = ""
    failures: tuple[str, ...] = ()  # the validity check's reasons; empty: valid


def score_motion(motion: Motion, *, min_section_duration: float = 0.0) -> MotionScore:
    """Legibility and the observer's rank of the target at each cut of one motion."""
    layout, trajectory = motion.request.layout, motion.trajectory
    goals = layout.positions
    target = layout.ids.index(motion.request.target_id)
    ranks = []
    for cut in trajectory.cuts:
        order = point_position_ranking(trajectory.p_base_gripper[cut.index], goals)
        ranks.append(int(np.flatnonzero(order == target)[0]) + 1)
    check = motion.validity(min_section_duration=min_section_duration)
    return MotionScore(
        converged=motion.converged,
        min_clearance=check.min_clearance,
        closest_object=check.closest_object,
        end_error=check.end_error,
        cut_time_fractions=tuple(c.time_fraction for c in trajectory.cuts),
        cut_arc_fractions=tuple(c.arc_fraction for c in trajectory.cuts),
        section_durations=tuple(float(d) for d in trajectory.section_durations()),
        target_label=layout.by_id(motion.request.target_id).label,
        failures=check.failures,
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
    min_section_duration: float = 0.0,
) -> list[MotionScore]:
    """Scores of every (layout target, planner) motion."""
    requests = [
        MotionRequest(layout, target, planner)
        for layout in layouts
        for target in layout.targets
        for planner in planners
    ]
    motions = study_motions(requests, cache_dir=cache_dir, timing=timing, on_invalid="ignore")
    return [score_motion(m, min_section_duration=min_section_duration) for m in motions]


def format_report(layouts: Sequence[Layout], scores: Sequence[MotionScore]) -> str:
    """Plain-text tables: xi per variant, then mean scores per layout and planner."""
    lines = [
        "clutteredness xi (positions in metres; unit of each value in brackets)",
        f"  {'layout':<18}"
        + "".join(f"{f'{v} ({CLUTTER_UNITS[v]})':>16}" for v in CLUTTER_VARIANTS),
    ]
    for layout in layouts:
        values = "".join(
            f"{clutteredness(layout.positions, variant=v, unit=LAYOUT_UNIT):>16.4f}"
            for v in CLUTTER_VARIANTS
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
    lines += ["", *format_motion_table(scores)]
    return "\n".join(lines)


def _converged(value: bool | None) -> str:
    return {True: "yes", False: "NO", None: "-"}[value]


def format_motion_table(scores: Sequence[MotionScore]) -> list[str]:
    """One line per motion: converged, clearance, cut fractions, sections, legibility."""
    lines = [
        "per motion (clearance: gripper sphere to the nearest other object; cuts as fractions "
        "of time / of path length)",
        f"  {'layout':<18}{'target':>6}  {'planner':<16}{'converged':>10}{'clearance cm':>13}"
        f"{'nearest':>8}{'end cm':>7}  {'cuts (time)':<12}{'cuts (path)':<12}"
        f"{'sections s':<16}{'legibility':>10}  valid",
    ]
    for s in scores:
        lines.append(
            f"  {s.layout:<18}{s.target_label:>6}  {s.planner:<16}{_converged(s.converged):>10}"
            f"{100 * s.min_clearance:>13.1f}{s.closest_object or '-':>8}{100 * s.end_error:>7.1f}"
            f"  {' '.join(f'{v:.2f}' for v in s.cut_time_fractions):<12}"
            f"{' '.join(f'{v:.2f}' for v in s.cut_arc_fractions):<12}"
            f"{' '.join(f'{v:.1f}' for v in s.section_durations):<16}{s.legibility:>10.3f}"
            f"  {'yes' if not s.failures else 'NO: ' + '; '.join(s.failures)}"
        )
    invalid = sum(1 for s in scores if s.failures)
    lines.append(f"  {invalid} of {len(scores)} motions fail the validity check")
    return lines


__all__ = ["MotionScore", "format_motion_table", "format_report", "score_motion", "study_report"]
