"""The analysis' figures (matplotlib, Agg backend; PNG and SVG).

- ``rank_distance``: the paper's Figs. 4-5, the mean balanced distance of the guess at each rank
  position, a bar group per rank with one bar per planner, a panel per block x section.
- ``accuracy``: top-1 accuracy per section and planner, a panel per block, 95 % Wilson intervals.
- ``scores``: box plots of the rank-distance score per planner and section, a panel per block.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # before pyplot: no display, safe in server threads

import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from app.experimenter.analysis import AnalysisResult, CellSummary  # noqa: E402

FIGURES = ("rank_distance", "accuracy", "scores")
TITLES = {
    "rank_distance": "Mean balanced distance of the guess at each rank (paper Figs. 4-5)",
    "accuracy": "Top-1 accuracy with 95 % Wilson intervals",
    "scores": "Rank-distance scores",
}
FORMATS = ("png", "svg")
DPI = 110


def _blocks(result: AnalysisResult) -> list[str]:
    present = {c.block for c in result.descriptives}
    return [b for b in result.blocks if b in present] + sorted(present - set(result.blocks))


def _planners(result: AnalysisResult) -> list[str]:
    present = {c.planner for c in result.descriptives}
    return [p for p in result.planners if p in present] + sorted(present - set(result.planners))


def _cells(result: AnalysisResult) -> dict[tuple[str, str, int], CellSummary]:
    return {(c.block, c.planner, c.section): c for c in result.descriptives}


def _empty(fig: Figure) -> Figure:
    ax = fig.add_subplot()
    ax.text(0.5, 0.5, "No rankings match the selection", ha="center", va="center")
    ax.set_axis_off()
    return fig


def rank_distance_figure(result: AnalysisResult) -> Figure:
    blocks, planners, sections = _blocks(result), _planners(result), list(result.sections)
    if not result.descriptives:
        return _empty(Figure(figsize=(6, 3)))
    cells = _cells(result)
    fig = Figure(figsize=(4.2 * len(sections), 3.2 * len(blocks)), layout="constrained")
    axes = fig.subplots(len(blocks), len(sections), squeeze=False, sharey=True)
    n_ranks = max(len(c.mean_balanced_distance) for c in result.descriptives)
    x = np.arange(1, n_ranks + 1)
    width = 0.8 / max(len(planners), 1)
    for i, block in enumerate(blocks):
        for j, section in enumerate(sections):
            ax = axes[i][j]
            for k, planner in enumerate(planners):
                cell = cells.get((block, planner, section))
                if cell is None:
                    continue
                offset = (k - (len(planners) - 1) / 2) * width
                values = list(cell.mean_balanced_distance)
                ax.bar(x[: len(values)] + offset, values, width, label=planner)
            ax.set_title(f"{block}: section {section}")
            ax.set_xticks(x)
            ax.set_xlabel("rank")
            if j == 0:
                ax.set_ylabel("mean balanced distance")
    axes[0][0].legend(fontsize="small")
    return fig


def accuracy_figure(result: AnalysisResult) -> Figure:
    blocks, planners, sections = _blocks(result), _planners(result), list(result.sections)
    if not result.descriptives:
        return _empty(Figure(figsize=(6, 3)))
    cells = _cells(result)
    fig = Figure(figsize=(4.2 * len(blocks), 3.2), layout="constrained")
    axes = fig.subplots(1, len(blocks), squeeze=False, sharey=True)[0]
    x = np.arange(len(sections))
    width = 0.8 / max(len(planners), 1)
    for ax, block in zip(axes, blocks, strict=True):
        for k, planner in enumerate(planners):
            found = [(j, cells[(block, planner, s)]) for j, s in enumerate(sections)
                     if (block, planner, s) in cells]  # fmt: skip
            if not found:
                continue
            xs = np.array([j for j, _ in found]) + (k - (len(planners) - 1) / 2) * width
            acc = np.array([c.accuracy for _, c in found])
            low = np.array([c.accuracy_low for _, c in found])
            high = np.array([c.accuracy_high for _, c in found])
            ax.bar(xs, acc, width, label=planner)
            ax.errorbar(xs, acc, yerr=[acc - low, high - acc], fmt="none", ecolor="black",
                        capsize=3)  # fmt: skip
        ax.set_title(block)
        ax.set_xticks(x, [f"section {s}" for s in sections])
        ax.set_ylim(0, 1)
    axes[0].set_ylabel("top-1 accuracy")
    axes[0].legend(fontsize="small")
    return fig


def scores_figure(result: AnalysisResult) -> Figure:
    blocks, planners, sections = _blocks(result), _planners(result), list(result.sections)
    if result.rows.empty:
        return _empty(Figure(figsize=(6, 3)))
    rows = result.rows
    fig = Figure(figsize=(4.2 * len(blocks), 3.4), layout="constrained")
    axes = fig.subplots(1, len(blocks), squeeze=False, sharey=True)[0]
    for ax, block in zip(axes, blocks, strict=True):
        data, labels = [], []
        for section in sections:
            for planner in planners:
                cell = rows[
                    (rows["block"] == block)
                    & (rows["planner"] == planner)
                    & (rows["section"] == section)
                ]
                data.append(cell["rank_distance_score"].dropna().to_numpy())
                labels.append(f"{planner}\ns{section}")
        ax.boxplot(data, tick_labels=labels)
        ax.set_title(block)
        ax.tick_params(axis="x", labelsize="small")
    axes[0].set_ylabel("rank-distance score (lower is better)")
    return fig


BUILDERS: dict[str, Callable[[AnalysisResult], Figure]] = {
    "rank_distance": rank_distance_figure,
    "accuracy": accuracy_figure,
    "scores": scores_figure,
}


def figure_bytes(result: AnalysisResult, name: str, fmt: str = "png") -> bytes:
    """One figure as PNG or SVG bytes (KeyError for an unknown name, ValueError for a format)."""
    if fmt not in FORMATS:
        raise ValueError(f"figures are written as {FORMATS}, not {fmt!r}")
    fig = BUILDERS[name](result)
    out = io.BytesIO()
    # No metadata: the SVG then names no external resources (and files are reproducible).
    metadata = {"Date": None} if fmt == "svg" else {"Software": None}
    fig.savefig(out, format=fmt, dpi=DPI, metadata=metadata)
    return out.getvalue()


def figure_png(result: AnalysisResult, name: str) -> bytes:
    """PNG bytes of one figure, for the dashboard."""
    return figure_bytes(result, name, "png")


def write_figures(result: AnalysisResult, out_dir: Path) -> list[str]:
    """Every figure as PNG and SVG in `out_dir` (created); the file names written."""
    out_dir.mkdir(parents=True, exist_ok=True)
    names = []
    for name in FIGURES:
        for fmt in FORMATS:
            file_name = f"{name}.{fmt}"
            (out_dir / file_name).write_bytes(figure_bytes(result, name, fmt))
            names.append(file_name)
    return names
