"""The analysis as one self-contained HTML file (``python -m app report --out DIR``).

The page embeds its figures as PNG data: URIs and its styles in the page: it opens anywhere,
offline. Next to it: ``analysis.csv`` (the tests and model terms), ``descriptives.csv`` (the
descriptives), both with the selection in columns, and ``figures/`` (PNG, SVG).
"""

from __future__ import annotations

import base64
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import jinja2
import pandas as pd

from app.core.resources import TEMPLATE_DIR
from app.experimenter import figures
from app.experimenter.analysis import AnalysisResult, Selection, analyse
from app.experimenter.exposure import EXPOSURE_TOLERANCE, PlannerExposure, exposure_gaps
from app.experimenter.numbers import FILTERS
from app.experimenter.selection import command
from app.experimenter.tables import write_tables
from app.study.definition import StudyDefinition
from planners import load_layout

REPORT_TEMPLATE = "analysis_report.html"
REPORT_FILE = "analysis-report.html"


def environment() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(TEMPLATE_DIR),
        autoescape=jinja2.select_autoescape(["html"]),
        undefined=jinja2.StrictUndefined,
    )
    env.filters.update(FILTERS)
    return env


def study_order(
    definition: StudyDefinition | None,
) -> tuple[tuple[str, ...] | None, tuple[str, ...] | None]:
    """H1's blocks and H2's planners in the definition's order, when it has two of each."""
    if definition is None:
        return None, None
    blocks = tuple(b.name for b in definition.blocks)
    planners = tuple(definition.planners)
    return (blocks if len(blocks) == 2 else None), (planners if len(planners) == 2 else None)


def layout_sizes(definition: StudyDefinition | None) -> dict[str, int]:
    """Each block's number of objects (a layout that does not load is left out)."""
    sizes: dict[str, int] = {}
    for block in definition.blocks if definition is not None else ():
        try:
            sizes[block.name] = len(load_layout(block.layout).objects)
        except ValueError:
            continue
    return sizes


def analyse_study(
    responses: pd.DataFrame,
    participants: pd.DataFrame,
    definition: StudyDefinition | None,
    selection: Selection | None = None,
    *,
    models: bool = True,
) -> AnalysisResult:
    """The analysis with the definition's block and planner order (the data's otherwise)."""
    blocks, planners = study_order(definition)
    selection = selection or Selection()
    return analyse(responses, participants, selection=selection, blocks=blocks,
                   planners=planners, models=models,
                   n_objects=layout_sizes(definition))  # fmt: skip


def data_uri(png: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png).decode("ascii")


def render_report(
    result: AnalysisResult,
    *,
    title: str,
    at: datetime | None = None,
    nobody: str = "",
    exposure: Sequence[PlannerExposure] = (),
) -> str:
    """The report page's HTML (`nobody`: who exists when the selection matched no rankings;
    ``exposure``: the study's, ``study_exposure``, adds its table)."""
    images = [
        {"name": name, "title": figures.TITLES[name],
         "src": data_uri(figures.figure_png(result, name))}
        for name in figures.FIGURES
    ]  # fmt: skip
    return (
        environment()
        .get_template(REPORT_TEMPLATE)
        .render(
            result=result,
            title=title,
            images=images,
            at=(at or datetime.now(UTC)),
            nobody=nobody,
            command=command("report", result.selection),
            exposure=tuple(exposure),
            exposure_gaps=exposure_gaps(exposure),
            exposure_tolerance=EXPOSURE_TOLERANCE,
            figure_caption=figures.caption(result),
        )  # fmt: skip
    )


@dataclass(frozen=True)
class ReportFiles:
    page: Path
    rows: dict[str, int]  # data rows of analysis.csv and descriptives.csv
    note: str  # "" when rankings matched, else who exists and which switch includes them


def write_report_files(
    out_dir: Path,
    responses: pd.DataFrame,
    participants: pd.DataFrame,
    definition: StudyDefinition | None,
    selection: Selection | None = None,
    *,
    exposure: Sequence[PlannerExposure] = (),
) -> ReportFiles:
    """Analyse and write the report page, analysis.csv, descriptives.csv and the figures into
    `out_dir` (``exposure``: the study's exposure table, shown in the page)."""
    result = analyse_study(responses, participants, definition, selection)
    out_dir.mkdir(parents=True, exist_ok=True)
    title = definition.title if definition is not None else "Legibility study"
    size = definition.ranking_size if definition is not None else None
    tables = write_tables(out_dir, result, responses, participants, ranking_size=size)
    page = out_dir / REPORT_FILE
    html = render_report(result, title=title, nobody=tables.note, exposure=exposure)
    page.write_text(html, encoding="utf-8")
    figures.write_figures(result, out_dir / "figures")
    return ReportFiles(page=page, rows=tables.rows, note=tables.note)
