"""What the server keeps in memory to run a study: layouts, step sequence, every trial's motion.

Motions come from the planners' study cache (planned once, then read from disk in milliseconds);
the viewer gets each sample's arm joint rotations precomputed, so playback is only indexing.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.study.definition import StudyDefinition
from app.study.flow import Step, build_steps
from app.study.page import StepPages, build_step_pages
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

MotionKey = tuple[str, int, str]  # (block, target id, planner)


@dataclass(frozen=True)
class PlayableMotion:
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
    definition: StudyDefinition
    steps: tuple[Step, ...]
    layouts: Mapping[str, Layout]  # by block name
    motions: Mapping[MotionKey, PlayableMotion]
    pages: StepPages  # the participant page's texts and objects, per step

    def motion(self, block: str, target_id: int, planner: str) -> PlayableMotion:
        """The precomputed motion of one trial."""
        return self.motions[(block, target_id, planner)]


def arm_rotations(baxter: Baxter, q_arm: np.ndarray) -> np.ndarray:
    """Local rotations of the 7 arm joint frames for each sample. Shape: (T, 7) -> (T, 7, 4)."""
    wxyz, _xyz = baxter.local_joint_poses(q_arm)
    return np.ascontiguousarray(wxyz[:, list(baxter.arm_joint_indices), :])


def build_runtime(definition: StudyDefinition, *, rate_hz: float, cache_dir: Path) -> StudyRuntime:
    """Load the definition's layouts and every motion it can schedule (cached on disk).

    ValueError naming each motion that fails the validity check (planners.validity)."""
    baxter = load_baxter()
    layouts = {block.name: load_layout(block.layout) for block in definition.blocks}
    keys: list[MotionKey] = [
        (block.name, target, planner)
        for block in definition.blocks
        for target in block.targets
        for planner in definition.planners
    ]
    if definition.practice is not None:
        practice = definition.practice
        keys.append((practice.block, practice.target, practice.planner))
    keys = list(dict.fromkeys(keys))  # the practice motion may also be a study motion
    planned = study_motions(
        [MotionRequest(layouts[block], target, planner) for block, target, planner in keys],
        cache_dir=cache_dir,
        timing=Timing(rate_hz=rate_hz, n_sections=definition.n_sections),
        baxter=baxter,
        on_invalid="error",  # a motion through an object, or off its target, stops the study
    )
    motions = {
        key: PlayableMotion(trajectory=m.trajectory, arm_wxyz=arm_rotations(baxter, m.trajectory.q))
        for key, m in zip(keys, planned, strict=True)
    }
    steps = build_steps(definition)
    return StudyRuntime(
        definition=definition,
        steps=steps,
        layouts=layouts,
        motions=motions,
        pages=build_step_pages(definition, steps, layouts),
    )
