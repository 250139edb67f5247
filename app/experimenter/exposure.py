"""How much of each motion participants have seen when they rank: the exposure at every cut.

A cut is the pause after a section. Where it falls is a choice of the study (``section_cut``):
under the published rule ("waypoints") it depends on how many waypoints a planner makes, so two
planners can be paused at very different points of their motions, and a planner seen for longer
is guessed better for that alone. The table here says, per block x planner, where each cut
falls, as fractions of the motion's time and of the gripper path's length (the planners' own
``SectionCut`` values), and how far the gripper then is from its target in the table plane (the
x-y distance the score is measured in); mean and range over the block's targets (the practice
motion left out).

``exposure_gaps`` names the cuts where the planners' mean fractions differ by more than
``EXPOSURE_TOLERANCE``: the Study page and the report show them, ``python -m app serve`` logs
them. Only ranked cuts count (a pause nobody ranks after confounds nothing).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from app.study.runtime import StudyRuntime
from planners import Trajectory

# The largest difference between two planners' mean cut fractions (of time or of path, at a
# ranked cut, in one block) that passes without a warning: 5 percentage points of the motion.
EXPOSURE_TOLERANCE = 0.05


@dataclass(frozen=True)
class Spread:
    """A value over a block's targets: its mean, least and largest."""

    mean: float
    low: float
    high: float

    @classmethod
    def of(cls, values: Sequence[float]) -> Spread:
        array = np.asarray(values, dtype=float)
        return cls(float(array.mean()), float(array.min()), float(array.max()))


@dataclass(frozen=True)
class MotionCut:
    """One motion at one cut (the pause after section ``cut``)."""

    cut: int
    ranked: bool  # participants rank after this section
    time_fraction: float  # of the motion's duration
    path_fraction: float  # of the gripper path's length
    distance_m: float  # gripper to target in the table plane (x-y)


@dataclass(frozen=True)
class CutExposure:
    """A block x planner at one cut, over the block's targets."""

    cut: int
    ranked: bool
    time_fraction: Spread
    path_fraction: Spread
    distance_m: Spread


@dataclass(frozen=True)
class PlannerExposure:
    """Every cut of one planner's motions in one block."""

    block: str
    planner: str
    n_motions: int
    cuts: tuple[CutExposure, ...]


@dataclass(frozen=True)
class ExposureGap:
    """A ranked cut at which two planners' mean fractions (of time, or of path) differ by more
    than the tolerance: the planner paused latest and the one paused earliest."""

    block: str
    cut: int
    late: str  # the planner paused latest (by the larger of the two differences)
    early: str
    time_means: tuple[float, float]  # (late's, early's) mean time fraction
    path_means: tuple[float, float]  # (late's, early's) mean path fraction
    tolerance: float

    @property
    def difference(self) -> float:
        """The larger of the two differences (time, path)."""
        return max(self.time_means[0] - self.time_means[1], self.path_means[0] - self.path_means[1])

    @property
    def words(self) -> str:
        (late_t, early_t), (late_p, early_p) = self.time_means, self.path_means
        return (
            f"{self.block}, pause after section {self.cut}: {self.late}'s motions pause at "
            f"{late_t:.0%} of their time ({late_p:.0%} of their path), {self.early}'s at "
            f"{early_t:.0%} ({early_p:.0%}), more than {self.tolerance:.0%} apart: participants "
            f"have seen more of {self.late}'s motions when they rank, so a planner difference "
            "there may come from the exposure rather than from the planner"
        )


def motion_cuts(
    trajectory: Trajectory, target_position: Sequence[float] | np.ndarray, ranked: Sequence[int]
) -> tuple[MotionCut, ...]:
    """Every cut of one motion: where it falls and how far the gripper is from the target.

    Shape: target_position (3,) in the trajectory's base frame.
    """
    target = np.asarray(target_position, dtype=float)
    return tuple(
        MotionCut(
            cut=k,
            ranked=k in ranked,
            time_fraction=cut.time_fraction,
            path_fraction=cut.arc_fraction,
            distance_m=float(np.linalg.norm(trajectory.p_base_gripper[cut.index, :2] - target[:2])),
        )
        for k, cut in enumerate(trajectory.cuts, start=1)
    )


def study_exposure(runtime: StudyRuntime) -> tuple[PlannerExposure, ...]:
    """Per block x planner (the definition's order), each cut over the block's targets."""
    definition = runtime.definition
    ranked = definition.rank_after_sections
    table = []
    for block in definition.blocks:
        layout = runtime.layouts[block.name]
        for planner in definition.planners:
            motions = [
                motion_cuts(
                    runtime.motion(block.name, target, planner).trajectory,
                    layout.by_id(target).position,
                    ranked,
                )
                for target in block.targets
            ]
            cuts = tuple(
                CutExposure(
                    cut=k,
                    ranked=k in ranked,
                    time_fraction=Spread.of([m[k - 1].time_fraction for m in motions]),
                    path_fraction=Spread.of([m[k - 1].path_fraction for m in motions]),
                    distance_m=Spread.of([m[k - 1].distance_m for m in motions]),
                )
                for k in range(1, definition.n_sections)
            )
            table.append(PlannerExposure(block.name, planner, len(motions), cuts))
    return tuple(table)


def exposure_gaps(
    table: Sequence[PlannerExposure], tolerance: float = EXPOSURE_TOLERANCE
) -> tuple[ExposureGap, ...]:
    """The ranked cuts where two planners of a block are paused, on average, more than
    ``tolerance`` apart (of the motion's time or of its path): the latest against the earliest.
    """
    gaps = []
    for block in dict.fromkeys(row.block for row in table):
        rows = [row for row in table if row.block == block]
        if len(rows) < 2:
            continue
        for index, cut in enumerate(rows[0].cuts):
            if not cut.ranked:
                continue
            time = {row.planner: row.cuts[index].time_fraction.mean for row in rows}
            path = {row.planner: row.cuts[index].path_fraction.mean for row in rows}
            by = time if np.ptp(list(time.values())) >= np.ptp(list(path.values())) else path
            late, early = max(by, key=by.__getitem__), min(by, key=by.__getitem__)
            if max(np.ptp(list(time.values())), np.ptp(list(path.values()))) > tolerance:
                gaps.append(
                    ExposureGap(
                        block=block,
                        cut=cut.cut,
                        late=late,
                        early=early,
                        time_means=(time[late], time[early]),
                        path_means=(path[late], path[early]),
                        tolerance=tolerance,
                    )
                )
    return tuple(gaps)


def exposure_warnings(runtime: StudyRuntime, tolerance: float = EXPOSURE_TOLERANCE) -> list[str]:
    """One line per exposure gap of the study (none: the planners are paused alike)."""
    return [gap.words for gap in exposure_gaps(study_exposure(runtime), tolerance)]
