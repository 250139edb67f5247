"""analysis.csv and descriptives.csv, as the export and the report write them: the analysis'
rows with the selection in columns, and a note when nobody matched."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.experimenter import columns
from app.experimenter.analysis import CSV_COLUMNS, AnalysisResult, analysis_rows, descriptive_rows
from app.experimenter.csvfile import write_csv
from app.experimenter.selection import (
    Person,
    left_out,
    nobody_message,
    people_of,
    selection_columns,
)

ANALYSIS_FILE = "analysis.csv"
DESCRIPTIVES_FILE = "descriptives.csv"


def analysis_header() -> list[str]:
    return [*CSV_COLUMNS, *(c.name for c in columns.SELECTION_COLUMNS)]


def descriptives_header(ranking_size: int) -> list[str]:
    return [c.name for c in columns.descriptive_columns(ranking_size)]


def ranks_of(result: AnalysisResult, ranking_size: int | None) -> int:
    """How many rank columns descriptives.csv has: the study's ranking size, else the data's."""
    if ranking_size is not None:
        return ranking_size
    return max((len(c.mean_balanced_distance) for c in result.descriptives), default=0)


@dataclass(frozen=True)
class Tables:
    rows: dict[str, int]  # data rows per file
    note: str  # "" when rankings matched, else who exists and which switch includes them


def empty_note(result: AnalysisResult, people: list[Person], *, page: bool = False) -> str:
    """ "" when the selection has rankings; else who exists and which switch includes them."""
    if not result.empty:
        return ""
    groups = left_out(people, result.selection)
    return nobody_message(groups, result.selection, n_participants=len(people), page=page)


def write_tables(
    folder: Path,
    result: AnalysisResult,
    responses: Any,
    participants: Any,
    *,
    ranking_size: int | None,
) -> Tables:
    """analysis.csv and descriptives.csv of this analysis into `folder`."""
    note = empty_note(result, people_of(responses, participants))
    chosen = selection_columns(result.selection) | {"selection_note": note}
    tests = [{**row, **chosen} for row in analysis_rows(result)] or [chosen]
    cells = [{**row, **chosen} for row in descriptive_rows(result.descriptives)] or (
        [chosen] if note else []
    )
    n_ranks = ranks_of(result, ranking_size)
    return Tables(
        rows={
            ANALYSIS_FILE: write_csv(folder / ANALYSIS_FILE, analysis_header(), tests),
            DESCRIPTIVES_FILE: write_csv(
                folder / DESCRIPTIVES_FILE, descriptives_header(n_ranks), cells
            ),
        },
        note=note,
    )
