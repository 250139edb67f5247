"""What the server keeps in memory to run a study: layouts, step sequence, every trial's motion.

Motions come from the planners' study cache (planned once, then read from disk in milliseconds);
the viewer gets each sample's arm joint rotations precomputed, so playback is only indexing.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from app.study.assignment import assign_schedule
from app.study.definition import StudyDefinition
from app.study.flow import Step, build_steps
from app.study.step_pages import StepPages, build_step_pages
from app.vocabulary import StepKind
from planners import (
    Baxter,
    Layout,
    Motion,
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
    """A trial's trajectory and, per sample, the viewer's arm joint rotations (7, 4).

    ``from_start``: the sections whose play starts at the home pose instead of the pause
    (the study's ``section_playback``); a play always ends at its section's end.
    """

    trajectory: Trajectory
    arm_wxyz: np.ndarray  # Shape: (T, 7, 4)
    from_start: frozenset[int] = frozenset()

    def play_slice(self, section: int) -> tuple[int, int]:
        """Sample range [start, stop] (both inclusive) a play of `section` shows."""
        start, stop = self.trajectory.section_slice(section)
        return (0 if section in self.from_start else start), stop

    def play_fractions(self, section: int) -> tuple[float, float, float, float]:
        """Where a play of `section` starts and ends: (start time, end time, start path, end
        path), each a fraction of the whole motion's duration or gripper path length."""
        bounds = self.trajectory.boundary_fractions()
        start = (0.0, 0.0) if section in self.from_start else bounds[section - 1]
        end = bounds[section]
        return start[0], end[0], start[1], end[1]

    def section_samples(self, section: int) -> np.ndarray:
        """Arm rotations a play of `section` shows, both ends included. Shape: (S, 7, 4)."""
        start, stop = self.play_slice(section)
        return self.arm_wxyz[start : stop + 1]

    def rest_before(self, section: int) -> np.ndarray:
        """Arm pose where a play of `section` starts. Shape: (7, 4)."""
        return self.arm_wxyz[self.play_slice(section)[0]]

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

    def watch_seconds(self) -> float:
        """Seconds of motion one participant watches at real-time speed: every play step once
        (practice included, repeats not). Every schedule holds the same motions, so any does."""
        trials = assign_schedule(self.definition, 0).trials
        total = 0.0
        for step in self.steps:
            if step.kind != StepKind.PLAY:
                continue
            assert step.trial is not None and step.section is not None
            trial = trials[step.trial]
            motion = self.motion(trial.block, trial.target_id, trial.planner)
            start, stop = motion.play_slice(step.section)
            total += float(motion.trajectory.t[stop] - motion.trajectory.t[start])
        return total


def arm_rotations(baxter: Baxter, q_arm: np.ndarray) -> np.ndarray:
    """Local rotations of the 7 arm joint frames for each sample. Shape: (T, 7) -> (T, 7, 4)."""
    wxyz, _xyz = baxter.local_joint_poses(q_arm)
    return np.ascontiguousarray(wxyz[:, list(baxter.arm_joint_indices), :])


def block_timing(definition: StudyDefinition, block: str, rate_hz: float) -> Timing:
    """How this block's motions are timed and cut (the block's settings, else the study's)."""
    section_cut, section_timing = definition.sectioning_of(block)
    return Timing(
        rate_hz=rate_hz,
        n_sections=definition.n_sections,
        section_cut=section_cut,
        section_timing=section_timing,
    )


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
    timings = {
        block.name: block_timing(definition, block.name, rate_hz) for block in definition.blocks
    }
    planned: dict[MotionKey, Motion] = {}
    for timing in dict.fromkeys(timings.values()):  # one batch per distinct timing
        batch = [key for key in keys if timings[key[0]] == timing]
        planned.update(
            zip(
                batch,
                study_motions(
                    [MotionRequest(layouts[b], target, planner) for b, target, planner in batch],
                    cache_dir=cache_dir,
                    timing=timing,
                    baxter=baxter,
                    # a motion through an object, off its target or too short stops the study
                    on_invalid="error",
                    min_section_duration=definition.min_section_duration,
                ),
                strict=True,
            )
        )
    from_start = frozenset(
        s for s in range(1, definition.n_sections + 1) if definition.plays_from_start(s)
    )
    motions = {
        key: PlayableMotion(
            trajectory=planned[key].trajectory,
            arm_wxyz=arm_rotations(baxter, planned[key].trajectory.q),
            from_start=from_start,
        )
        for key in keys
    }
    steps = build_steps(definition)
    return StudyRuntime(
        definition=definition,
        steps=steps,
        layouts=layouts,
        motions=motions,
        pages=build_step_pages(definition, steps, layouts),
    )
