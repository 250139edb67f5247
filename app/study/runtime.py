"""What the server needs in memory to run a design: layouts, step sequence, every trial's motion.

Motions come from the planners' study cache (planned once, then read from disk in milliseconds);
the viewer gets each sample's arm joint rotations precomputed, so playback is only indexing.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.study.design import StudyDesign
from app.study.flow import Step, build_steps
from planners import (
    Baxter,
    Layout,
    MotionRequest,
    Timing,
    Trajectory,
    load_baxter,
    load_layout,
    study_motions,
)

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


def build_runtime(design: StudyDesign, *, rate_hz: float, cache_dir: Path) -> StudyRuntime:
    """Load the design's layouts and every (setup, target, planner) motion (cached on disk)."""
    baxter = load_baxter()
    layouts = {setup.name: load_layout(setup.layout) for setup in design.setups}
    keys: list[MotionKey] = []
    requests: list[MotionRequest] = []
    for setup in design.setups:
        for target in setup.targets:
            for planner in design.planners:
                keys.append((setup.name, target, planner))
                requests.append(MotionRequest(layouts[setup.name], target, planner))
    planned = study_motions(
        requests,
        cache_dir=cache_dir,
        timing=Timing(rate_hz=rate_hz, n_sections=design.n_sections),
        baxter=baxter,
    )
    motions = {
        key: Motion(trajectory=m.trajectory, arm_wxyz=arm_rotations(baxter, m.trajectory.q))
        for key, m in zip(keys, planned, strict=True)
    }
    steps = build_steps(
        n_trials=design.trials_per_participant,
        n_sections=design.n_sections,
        rank_after=design.rank_after_sections,
    )
    return StudyRuntime(design=design, steps=steps, layouts=layouts, motions=motions)
