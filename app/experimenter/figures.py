"""The analysis' figures (matplotlib, Agg backend; PNG and SVG).

- ``rank_distance``: the paper's Figs. 4-5, the mean balanced distance of the guess at each rank
  position, a bar group per rank with one bar per planner, a panel per block x section.
- ``accuracy``: top-1 accuracy per section and planner, a panel per block, 95 % Wilson
  intervals and the chance line (1 / the block's number of objects).
- ``scores``: box plots of the rank-distance score per planner and section, a panel per block.

Every figure names the planners by their display names, labels every panel's axes, gives each
panel's n, says in a caption whose rankings it shows (the selection), and is marked "SIMULATED
DATA" across when every analysed participant is a simulated one.
"""

from __future__ import annotations

import io
import textwrap
from collections.abc import Callable, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # before pyplot: no display, safe in server threads

import numpy as np  # noqa: E402
from matplotlib.axes import Axes  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from app.experimenter.analysis import AnalysisResult, CellSummary  # noqa: E402
from app.experimenter.labels import planner_label  # noqa: E402

FIGURES = ("rank_distance", "accuracy", "scores")
TITLES = {
    "rank_distance": "Mean balanced distance of the guess at each rank (paper Figs. 4-5)",
    "accuracy": "Top-1 accuracy with 95 % Wilson intervals and the chance line",
    "scores": "Rank-distance scores",
}
FORMATS = ("png", "svg")
DPI = 110
SIMULATED = "SIMULATED DATA"
MIN_WIDTH = 7.5  # inches: room for the caption and the legend under a single panel
CAPTION_CHARS_PER_INCH = 17  # at the caption's 7.5 pt
CHANCE_GID = "chance"  # the gid of the chance lines (tests find them by it)
CAPTION_GID = "caption"
SIMULATED_GID = "simulated"


def _blocks(result: AnalysisResult) -> list[str]:
    present = {c.block for c in result.descriptives}
    return [b for b in result.blocks if b in present] + sorted(present - set(result.blocks))


def _planners(result: AnalysisResult) -> list[str]:
    present = {c.planner for c in result.descriptives}
    return [p for p in result.planners if p in present] + sorted(present - set(result.planners))


def _cells(result: AnalysisResult) -> dict[tuple[str, str, int], CellSummary]:
    return {(c.block, c.planner, c.section): c for c in result.descriptives}


def _colours(planners: list[str]) -> dict[str, str]:
    """One colour per planner, the same in every figure of one analysis."""
    return {p: f"C{i}" for i, p in enumerate(planners)}


def _n(result: AnalysisResult, block: str, section: int | None = None) -> str:
    """The panel's n: participants and rankings in the block (and section)."""
    rows = result.rows[result.rows["block"] == block]
    if section is not None:
        rows = rows[rows["section"] == section]
    people = rows["participant_id"].nunique()
    return f"n = {people} participant{'' if people == 1 else 's'}, {len(rows)} rankings"


def caption(result: AnalysisResult) -> str:
    """Who is in the figure: the selection, the participants per kind, the rankings."""
    kinds = ", ".join(f"{n} {kind}" for kind, n in result.kinds) or "none"
    people = "participant" if result.n_participants == 1 else "participants"
    return (
        f"Selection: {result.selection.words}. {result.n_participants} {people} ({kinds}), "
        f"{result.n_rankings} rankings."
    )


def _frame(fig: Figure, result: AnalysisResult) -> Figure:
    """The caption over the panels and, for simulated participants only, the mark across."""
    # Above the panels (the layout keeps room for it; below them is the legend's place).
    text = textwrap.fill(caption(result), int(fig.get_figwidth() * CAPTION_CHARS_PER_INCH))
    fig.suptitle(text, fontsize=7.5, color="#333333", gid=CAPTION_GID)
    if result.only_simulated:
        fig.text(0.5, 0.55, SIMULATED, ha="center", va="center", rotation=20, fontsize=44,
                 fontweight="bold", color="#c0392b", alpha=0.22, gid=SIMULATED_GID,
                 zorder=10)  # fmt: skip
    return fig


def _legend(fig: Figure, handles: Sequence[Patch | Line2D]) -> None:
    """One legend under the panels, in as many columns as the figure's width holds."""
    columns = min(len(handles), max(1, int(fig.get_figwidth() / 2.3)))
    fig.legend(handles=list(handles), loc="outside lower center", ncol=columns, fontsize="small")


def _width(panels: int, each: float) -> float:
    return max(each * panels, MIN_WIDTH)


def _empty(fig: Figure, result: AnalysisResult) -> Figure:
    ax = fig.add_subplot()
    ax.text(0.5, 0.5, "No rankings match the selection", ha="center", va="center")
    ax.set_axis_off()
    fig.text(0.01, 0.01, caption(result), ha="left", va="bottom", fontsize=7.5, wrap=True,
             gid=CAPTION_GID)  # fmt: skip
    return fig


def rank_distance_figure(result: AnalysisResult) -> Figure:
    blocks, planners, sections = _blocks(result), _planners(result), list(result.sections)
    if not result.descriptives:
        return _empty(Figure(figsize=(6, 3)), result)
    cells = _cells(result)
    colours = _colours(planners)
    fig = Figure(figsize=(_width(len(sections), 4.6), 3.4 * len(blocks) + 0.6),
                 layout="constrained")  # fmt: skip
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
                ax.bar(x[: len(values)] + offset, values, width, color=colours[planner],
                       label=planner_label(planner))  # fmt: skip
            ax.set_title(f"{block}, section {section}\n{_n(result, block, section)}", size=9)
            ax.set_xticks(x)
            ax.set_xlabel("rank position of the guess")
            ax.set_ylabel("mean balanced distance\nto the target (lower: better)")
            ax.yaxis.set_tick_params(labelleft=True)
    _legend(fig, [Patch(facecolor=colours[p], label=planner_label(p)) for p in planners])
    return _frame(fig, result)


def accuracy_figure(result: AnalysisResult) -> Figure:
    blocks, planners, sections = _blocks(result), _planners(result), list(result.sections)
    if not result.descriptives:
        return _empty(Figure(figsize=(6, 3)), result)
    cells = _cells(result)
    colours = _colours(planners)
    fig = Figure(figsize=(_width(len(blocks), 4.8), 4.2), layout="constrained")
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
            ax.bar(xs, acc, width, color=colours[planner], label=planner_label(planner))
            ax.errorbar(xs, acc, yerr=[acc - low, high - acc], fmt="none", ecolor="black",
                        capsize=3)  # fmt: skip
        _chance_line(ax, result, block)
        ax.set_title(f"{block}\n{_n(result, block)}", size=9)
        ax.set_xticks(x, [f"section {s}" for s in sections])
        ax.set_xlabel("section after which they ranked")
        ax.set_ylabel("top-1 accuracy (share of rankings)")
        ax.yaxis.set_tick_params(labelleft=True)
        ax.set_ylim(0, 1)
    handles: list[Patch | Line2D] = [
        Patch(facecolor=colours[p], label=planner_label(p)) for p in planners
    ]
    handles.append(Line2D([], [], color="black", marker="_", markersize=12, linestyle="none",
                          label="95 % Wilson interval"))  # fmt: skip
    if any(line.get_gid() == CHANCE_GID for ax in axes for line in ax.get_lines()):
        handles.append(Line2D([], [], color=CHANCE_COLOUR, linestyle="--",
                              label="chance: 1 / the block's number of objects"))  # fmt: skip
    _legend(fig, handles)
    return _frame(fig, result)


CHANCE_COLOUR = "#555555"


def _chance_line(ax: Axes, result: AnalysisResult, block: str) -> None:
    """Random guesses' top-1 accuracy in the block: 1 / its number of objects, named at the
    line's left end."""
    chance = result.chance(block)
    if np.isnan(chance):
        return
    n = result.n_objects[block]
    ax.axhline(chance, color=CHANCE_COLOUR, linestyle="--", linewidth=1.2, gid=CHANCE_GID,
               label=f"chance in {block}: 1/{n} objects")  # fmt: skip
    ax.text(-0.45, chance, f"chance 1/{n}", ha="left", va="bottom", fontsize="small",
            color=CHANCE_COLOUR, bbox={"facecolor": "white", "alpha": 0.8, "edgecolor": "none",
                                       "pad": 1})  # fmt: skip


def scores_figure(result: AnalysisResult) -> Figure:
    blocks, planners, sections = _blocks(result), _planners(result), list(result.sections)
    if result.rows.empty:
        return _empty(Figure(figsize=(6, 3)), result)
    rows = result.rows
    colours = _colours(planners)
    fig = Figure(figsize=(_width(len(blocks), 4.8), 4.2), layout="constrained")
    axes = fig.subplots(1, len(blocks), squeeze=False, sharey=True)[0]
    width = 0.8 / max(len(planners), 1)
    for ax, block in zip(axes, blocks, strict=True):
        for k, planner in enumerate(planners):
            data, positions = [], []
            for j, section in enumerate(sections):
                cell = rows[
                    (rows["block"] == block)
                    & (rows["planner"] == planner)
                    & (rows["section"] == section)
                ]
                data.append(cell["rank_distance_score"].dropna().to_numpy())
                positions.append(j + (k - (len(planners) - 1) / 2) * width)
            boxes = ax.boxplot(data, positions=positions, widths=width * 0.85,
                               patch_artist=True, manage_ticks=False)  # fmt: skip
            for box in boxes["boxes"]:
                box.set_facecolor(colours[planner])
                box.set_alpha(0.75)
            for median in boxes["medians"]:
                median.set_color("black")
        ax.set_xticks(np.arange(len(sections)), [f"section {s}" for s in sections])
        ax.set_xlim(-0.6, len(sections) - 0.4)
        ax.set_title(f"{block}\n{_n(result, block)}", size=9)
        ax.set_xlabel("section after which they ranked")
        ax.set_ylabel("rank-distance score (lower: better)")
        ax.yaxis.set_tick_params(labelleft=True)
    handles: list[Patch | Line2D] = [
        Patch(facecolor=colours[p], alpha=0.75, label=planner_label(p)) for p in planners
    ]
    handles += [
        Line2D([], [], color="black", label="median (box: quartiles; whiskers: 1.5 × IQR)"),
        Line2D([], [], color="black", marker="o", markerfacecolor="none", linestyle="none",
               label="beyond the whiskers"),
    ]  # fmt: skip
    _legend(fig, handles)
    return _frame(fig, result)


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
