"""A study as arrays for simulated observers, and their rankings scored and tabled.

``analysed_motions`` takes every analysed motion of a study once; simulated rankings of them are
scored as the export scores them (``app.experimenter.scores``: the rank-distance score, top-1
correctness and the paper's "first rank") and laid out as the rows the analysis reads.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from app.experimenter import analysis
from app.experimenter.scores import balanced_distance_table
from app.simulate.observers import block_camera
from app.study.runtime import MotionKey, StudyRuntime
from planners import SeenMotion


@dataclass(frozen=True)
class StudyMotions:
    """The analysed motions of a study as the simulation needs them (practice left out).

    ``keys[m]`` names motion m; ``seen[m]`` what is seen of it before each ranking;
    ``distances[m]`` every object's balanced distance to its target, in the layout's object order
    (Shape: (G_m,)); ``sections`` the ranked sections.
    """

    keys: tuple[MotionKey, ...]
    seen: tuple[SeenMotion, ...]
    distances: tuple[np.ndarray, ...]
    sections: tuple[int, ...]
    xi_order: tuple[str, ...]  # the blocks, as the analysis orders them
    planner_order: tuple[str, ...] = ()  # the definition's planners (H2: first vs second)


def analysed_motions(runtime: StudyRuntime, *, view: str = "3d") -> StudyMotions:
    """Every analysed (block, target, planner) motion, seen up to each ranked cut.

    ``view`` "camera": each block's camera (world frame in the definition) turned into the base
    frame of the motions and layouts.
    """
    definition = runtime.definition
    sections = definition.rank_after_sections
    keys: list[MotionKey] = []
    seen: list[SeenMotion] = []
    distances: list[np.ndarray] = []
    for block in definition.blocks:
        layout = runtime.layouts[block.name]
        camera = block_camera(definition, block.name) if view == "camera" else None
        for target in block.targets:
            table = balanced_distance_table(target, {o.id: o.position for o in layout.objects})
            for planner in definition.planners:
                trajectory = runtime.motion(block.name, target, planner).trajectory
                paths = tuple(
                    trajectory.p_base_gripper[: trajectory.section_slice(s)[1] + 1]
                    for s in sections
                )
                keys.append((block.name, target, planner))
                seen.append(
                    SeenMotion(
                        paths=paths,
                        goals=layout.positions,
                        target=layout.ids.index(target),
                        camera=camera,
                    )
                )
                distances.append(np.array([table[i] for i in layout.ids]))
    return StudyMotions(
        keys=tuple(keys),
        seen=tuple(seen),
        distances=tuple(distances),
        sections=tuple(sections),
        xi_order=tuple(b.name for b in definition.blocks),
        planner_order=tuple(definition.planners),
    )


def score_rankings(rankings: np.ndarray, motions: StudyMotions) -> tuple[np.ndarray, np.ndarray]:
    """The paper's rank-distance score and top-1 correctness of simulated rankings.

    The score sums the balanced distances of the objects ranked before the target (all ranks
    when it is not ranked; the target's own distance is 0), as ``scores.score_with_table``.
    Shape: rankings (P, M, S, K) goal indices -> (scores (P, M, S), correct (P, M, S) bool).
    """
    ranks = np.asarray(rankings)
    if ranks.ndim != 4 or ranks.shape[1] != len(motions.keys):
        raise ValueError(
            f"rankings must have shape (P, {len(motions.keys)}, S, K), got {ranks.shape}"
        )
    width = max(len(d) for d in motions.distances)
    table = np.zeros((len(motions.keys), width))
    for m, d in enumerate(motions.distances):
        table[m, : len(d)] = d
    targets = np.array([s.target for s in motions.seen])
    ranked = np.take_along_axis(table[None, :, None, :], ranks.reshape(*ranks.shape[:3], -1), -1)
    is_target = ranks == targets[None, :, None, None]
    before = np.cumsum(is_target, axis=-1) == 0  # ranks before the target's (all if absent)
    return (ranked * before).sum(axis=-1), is_target[..., 0]


def first_rank_distances(rankings: np.ndarray, motions: StudyMotions) -> np.ndarray:
    """The paper's "first rank": the balanced distance of the rank-1 guess (0 when it is the
    target), as responses.csv's ``balanced_distance_1``.

    Shape: rankings (P, M, S, K) goal indices -> (P, M, S).
    """
    ranks = np.asarray(rankings)
    first = np.empty(ranks.shape[:3])
    for m, d in enumerate(motions.distances):
        first[:, m, :] = d[ranks[:, m, :, 0]]
    return first


def response_frame(
    scores: np.ndarray,
    correct: np.ndarray,
    motions: StudyMotions,
    *,
    first_id: int = 1,
    first: np.ndarray | None = None,
) -> pd.DataFrame:
    """The rows the analysis reads, for one simulated study.

    Shape: scores, correct, first (the first rank's distance, optional) (n, M, S) -> n * M * S
    rows (participant_id, block, planner, section, target_id, rank_distance_score, correct,
    balanced_distance_1 when given).
    """
    n, m, s = scores.shape
    people = np.repeat(np.arange(first_id, first_id + n), m * s)
    motion = np.tile(np.repeat(np.arange(m), s), n)
    keys = np.array(motions.keys, dtype=object)
    columns = {
        "participant_id": [f"S{p:05d}" for p in people],
        "block": keys[motion, 0].astype(str),
        "planner": keys[motion, 2].astype(str),
        "section": np.tile(np.array(motions.sections), n * m),
        "target_id": keys[motion, 1].astype(int),
        "rank_distance_score": scores.reshape(-1),
        "correct": correct.reshape(-1),
    }
    if first is not None:
        columns[analysis.FIRST_RANK] = first.reshape(-1)
    return pd.DataFrame(columns)
