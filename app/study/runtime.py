"""What the server needs in memory to run a design: layouts, step sequence, every trial's motion.

Motions are computed once at start-up (a straight reach takes milliseconds); the viewer gets
each sample's arm joint rotations precomputed, so playback is only indexing.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from app.study.design import StudyDesign
from app.study.flow import Step, build_steps
from planners import (
    Q_HOME_RIGHT,
    Baxter,
    Layout,
    Trajectory,
    build_trajectory,
    load_baxter,
    load_layout,
    plan_straight_line,
)

STRAIGHT_LINE_WAYPOINTS = 60
# Peak gripper speed of a study reach (m/s). Slower than the planners' default so that even the
# shortest reach (0.37 m) gives sections of over a second to watch before each ranking.
REACH_PEAK_SPEED = 0.15

# planner name -> Cartesian path from start to target. Shape: (N, 3), base frame.
PathPlanner = Callable[[np.ndarray, np.ndarray, Layout], np.ndarray]
PATH_PLANNERS: dict[str, PathPlanner] = {
    "straight_line": lambda start, target, _layout: plan_straight_line(
        start, target, STRAIGHT_LINE_WAYPOINTS
    ),
}

MotionKey = tuple[str, int, str]  # (setup, target id, planner)


@dataclass(frozen=True)
class Motion:
    """A trial's trajectory and, per sample, the viewer's arm joint rotations (7, 4)."""

    trajectory: Trajectory
    arm_wxyz: np.ndarray  # Shape: (T, 7, 4)

    def section_samples(self, section: int) -> np.ndarray:
        """Arm rotations of one section, both ends included. Shape: (S, 7, 4)."""
        start, stop = self.trajectory.section_slice(section)
        return self.arm_wxyz[start : stop + 1]

    def rest_before(self, section: int) -> np.ndarray:
        """Arm pose where `section` starts. Shape: (7, 4)."""
        return self.arm_wxyz[self.trajectory.section_slice(section)[0]]

    def rest_after(self, section: int) -> np.ndarray:
        """Arm pose where `section` ends. Shape: (7, 4)."""
        return self.arm_wxyz[self.trajectory.section_slice(section)[1]]


@dataclass(frozen=True)
class StudyRuntime:
    design: StudyDesign
    steps: tuple[Step, ...]
    layouts: Mapping[str, Layout]  # by setup name
    motions: Mapping[MotionKey, Motion]

    def motion(self, setup: str, target_id: int, planner: str) -> Motion:
        """The precomputed motion of one trial."""
        return self.motions[(setup, target_id, planner)]


def arm_rotations(baxter: Baxter, q_arm: np.ndarray) -> np.ndarray:
    """Local rotations of the 7 arm joint frames for each sample. Shape: (T, 7) -> (T, 7, 4)."""
    wxyz, _xyz = baxter.local_joint_poses(q_arm)
    return np.ascontiguousarray(wxyz[:, list(baxter.arm_joint_indices), :])


def build_runtime(design: StudyDesign, *, rate_hz: float) -> StudyRuntime:
    """Load the design's layouts and compute every (setup, target, planner) motion."""
    baxter = load_baxter()
    T_base_home = baxter.fk(Q_HOME_RIGHT)
    p_home, R_home = T_base_home[:3, 3], T_base_home[:3, :3]
    layouts: dict[str, Layout] = {}
    motions: dict[MotionKey, Motion] = {}
    for setup in design.setups:
        layout = layouts[setup.name] = load_layout(setup.layout)
        positions = {obj.id: obj.position for obj in layout.objects}
        unknown = [t for t in setup.targets if t not in positions]
        if unknown:
            raise ValueError(f"setup {setup.name!r}: targets {unknown} are not in its layout")
        for target in setup.targets:
            for planner in design.planners:
                if planner not in PATH_PLANNERS:
                    raise ValueError(f"unknown planner {planner!r}")
                path = PATH_PLANNERS[planner](p_home, positions[target], layout)
                trajectory = build_trajectory(
                    path,
                    baxter=baxter,
                    q_start=Q_HOME_RIGHT,
                    R_base_gripper=R_home,
                    n_sections=design.n_sections,
                    rate_hz=rate_hz,
                    peak_speed=REACH_PEAK_SPEED,
                )
                motions[(setup.name, target, planner)] = Motion(
                    trajectory=trajectory, arm_wxyz=arm_rotations(baxter, trajectory.q)
                )
    steps = build_steps(
        n_trials=design.trials_per_participant,
        n_sections=design.n_sections,
        rank_after=design.rank_after_sections,
    )
    return StudyRuntime(design=design, steps=steps, layouts=layouts, motions=motions)
