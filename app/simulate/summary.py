"""What simulated participants ranked, at a glance: top-1 accuracy per block x planner x section.

Computed from the participants' records as the server stored them (the admin API's
participant record: schedule and rankings), practice trials left out as in the analysis.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class AccuracyRow:
    """Rankings of one block, planner and section, and how many had the target at rank 1."""

    block: str
    planner: str
    section: int
    rankings: int
    correct: int

    @property
    def accuracy(self) -> float:
        return self.correct / self.rankings if self.rankings else 0.0


def accuracy_rows(records: Iterable[Mapping[str, Any]]) -> list[AccuracyRow]:
    """Top-1 accuracy per (block, planner, section) over the records' non-practice rankings,
    sorted by block, planner and section."""
    counts: dict[tuple[str, str, int], list[int]] = {}
    for record in records:
        for trial in record["trials"]:
            if trial["is_practice"]:
                continue
            for ranking in trial["rankings"]:
                key = (trial["block"], trial["planner"], int(ranking["section"]))
                tally = counts.setdefault(key, [0, 0])
                tally[0] += 1
                tally[1] += int(ranking["ranking"][0] == trial["target_id"])
    return [
        AccuracyRow(block, planner, section, rankings=n, correct=correct)
        for (block, planner, section), (n, correct) in sorted(counts.items())
    ]


def accuracy_table(rows: list[AccuracyRow]) -> str:
    """The rows as an aligned text table (one line each, a header first)."""
    header = ("block", "planner", "section", "rankings", "top-1")
    cells = [
        (r.block, r.planner, str(r.section), str(r.rankings), f"{r.accuracy:.3f}") for r in rows
    ]
    widths = [max(len(line[i]) for line in (header, *cells)) for i in range(len(header))]
    numeric = (False, False, True, True, True)

    def line(values: tuple[str, ...]) -> str:
        return "  ".join(
            v.rjust(w) if right else v.ljust(w)
            for v, w, right in zip(values, widths, numeric, strict=True)
        ).rstrip()

    return "\n".join(line(values) for values in (header, *cells))
