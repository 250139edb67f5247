"""Hand-built and random frames in the export's responses.csv / participants.csv format."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

PLANNERS = ("bodden", "potential_field")
BLOCKS = (("uncluttered", "uncluttered-row", 1.0, 5), ("cluttered", "tool-sorting", 0.06, 10))
RANKS = 5


def ranking_row(
    participant: str,
    *,
    block: str = "uncluttered",
    planner: str = "bodden",
    section: int = 1,
    target_id: int = 1,
    score: float = 0.0,
    target_rank: int | None = 1,
    kind: str = "live",
    practice: bool = False,
    distances: tuple[float, ...] | None = None,
    trial_index: int = 0,
) -> dict[str, Any]:
    """One ranking as responses.csv has it."""
    xi = 1.0 if block == "uncluttered" else 0.06
    distances = distances or tuple(0.0 if k == 1 else float(k) for k in range(1, RANKS + 1))
    row: dict[str, Any] = {
        "participant_id": participant, "kind": kind, "is_pilot": kind == "pilot",
        "is_simulated": kind == "simulated", "is_excluded": False, "is_practice": practice,
        "trial_index": trial_index, "trial_number": None if practice else trial_index,
        "block": block, "layout": f"{block}-layout", "xi": xi, "target": f"obj{target_id}",
        "target_id": target_id, "planner": planner, "section": section,
        "section_end_time_fraction": section / 3, "section_end_path_fraction": section / 3,
        "target_rank": target_rank, "correct": target_rank == 1, "rank_distance_score": score,
        "rank_distance_complete": target_rank is not None, "response_ms": 1000,
        "client_response_ms": 990, "played_at": "", "submitted_at": "",
    }  # fmt: skip
    for k in range(1, RANKS + 1):
        row[f"rank_{k}"] = f"obj{k}"
        row[f"rank_{k}_id"] = k
        row[f"balanced_distance_{k}"] = distances[k - 1]
    return row


def participant_row(pid: str, kind: str = "live", status: str = "completed",
                    excluded: bool = False) -> dict[str, Any]:  # fmt: skip
    return {"participant_id": pid, "kind": kind, "status": status, "excluded": excluded}


def random_study(
    seed: int = 7, n_participants: int = 16, *, effect: float = 0.6
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """A random within-subjects study: every participant ranks every target x planner x section
    of both blocks; clutter and the Bodden planner make worse (higher) scores."""
    rng = np.random.default_rng(seed)
    rows = []
    people = []
    for p in range(n_participants):
        pid = f"p{p:03d}"
        people.append(participant_row(pid))
        skill = rng.normal(0, 0.3)
        index = 0
        rows.append(ranking_row(pid, planner="straight_line", practice=True, score=0.5,
                                target_rank=2, trial_index=index))  # fmt: skip
        for block, _layout, _xi, n_targets in BLOCKS:
            for target in range(1, n_targets + 1):
                target_effect = rng.normal(0, 0.2)
                for planner in PLANNERS:
                    index += 1
                    for section in (1, 2):
                        base = 0.3 + (1.2 if block == "cluttered" else 0.0)
                        base += effect * (planner == "bodden") * (block == "cluttered")
                        base += 0.4 * (section == 1) + skill + target_effect
                        rank = int(np.clip(round(rng.exponential(max(base, 0.05))) + 1, 1, 6))
                        target_rank = None if rank == 6 else rank
                        distances = tuple(float(rng.uniform(0.2, 2.0)) for _ in range(RANKS))
                        score = float(sum(distances[: (target_rank or 6) - 1]))
                        if target_rank is not None:
                            distances = tuple(
                                0.0 if k == target_rank - 1 else v for k, v in enumerate(distances)
                            )
                        rows.append(ranking_row(pid, block=block, planner=planner,
                                                section=section, target_id=target, score=score,
                                                target_rank=target_rank, distances=distances,
                                                trial_index=index))  # fmt: skip
    return pd.DataFrame(rows), pd.DataFrame(people)
