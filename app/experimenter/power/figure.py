"""The power figure: power against n, a panel per design of each hypothesis, as PNG."""

from __future__ import annotations

import io
from collections.abc import Callable
from typing import Literal

import matplotlib

matplotlib.use("Agg")  # before pyplot: no display, safe in server threads

from matplotlib.figure import Figure  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402

from app.experimenter.labels import planner_label  # noqa: E402
from app.experimenter.power.result import ALPHA, PowerResult, TestKey  # noqa: E402

DPI = 110
TARGET_POWER = 0.8  # the dash-dotted line of the figure: the usual planning goal
# The power figure's panels: (title, which tests). H1's two designs apart: the paper's
# Mann-Whitney on rankings, and the within-subjects Wilcoxon on participant means (added).
POWER_PANELS: tuple[tuple[str, Callable[[TestKey], bool]], ...] = (
    ("H1 clutter effect: Mann-Whitney U on rankings\n(treats rankings as independent, as the "
     "paper did)", lambda t: t.hypothesis == "H1" and t.test.startswith("Mann-Whitney")),
    ("H1 clutter effect: Wilcoxon on participant means\n(within subjects; added, not in the "
     "paper)", lambda t: t.hypothesis == "H1" and t.test.startswith("Wilcoxon")),
    ("H2 planner effect: Wilcoxon on participant means, paired\n{pair}",
     lambda t: t.hypothesis == "H2"),
)  # fmt: skip
# Line style per outcome: the legend under the figure says which is which.
LineStyle = Literal["-", "--", ":", "-."]
OUTCOME_STYLES: tuple[tuple[str, str, LineStyle], ...] = (
    ("first rank", "(first rank)", "--"),
    ("score", "", "-"),
    ("top-1 accuracy", "(top-1 accuracy)", ":"),
)
TARGET_COLOUR = "grey"
TARGET_LINE: LineStyle = "-."


def _outcome(test: TestKey) -> tuple[str, LineStyle]:
    """The outcome a test ran on and its line style."""
    for name, marker, style in OUTCOME_STYLES:
        if marker and marker in test.test:
            return name, style
    return "score", "-"


def power_figure(result: PowerResult) -> Figure:
    """Power against n, a panel per design of each hypothesis (H1 Mann-Whitney, H1 paired, H2;
    normality left out); colour: the planner (H1) or block (H2) and section; line style: the
    outcome; the target power dash-dotted. Every style is in a legend; the figure is marked as
    simulated (it is made of simulated observers only)."""
    panels = [(title, [i for i, t in enumerate(result.tests) if chosen(t)])
              for title, chosen in POWER_PANELS]  # fmt: skip
    panels = [(title, tests) for title, tests in panels if tests]
    fig = Figure(figsize=(5.6 * max(1, len(panels)), 6.2), layout="constrained")
    if not panels:
        ax = fig.add_subplot()
        ax.text(0.5, 0.5, "No H1 or H2 test ran", ha="center", va="center")
        ax.set_axis_off()
        return fig
    axes = fig.subplots(1, len(panels), squeeze=False, sharey=True)[0]
    for ax, (title, tests) in zip(axes, panels, strict=True):
        colours: dict[str, str] = {}
        for i in tests:
            test = result.tests[i]
            where = test.block if test.hypothesis == "H2" else planner_label(test.planner)
            cell = f"{where}, section {test.section}"
            colour = colours.setdefault(cell, f"C{len(colours)}")
            _, style = _outcome(test)
            ax.plot(result.ns, result.power[i], style, color=colour, marker="o", markersize=4)
        ax.axhline(TARGET_POWER, color=TARGET_COLOUR, linestyle=TARGET_LINE, linewidth=1)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xscale("log")
        ax.minorticks_off()  # the sample sizes are the ticks
        ax.set_xticks(result.ns, [str(n) for n in result.ns])
        ax.set_xlabel("participants (n)")
        ax.set_ylabel(f"power (share of runs with p < {ALPHA})")
        ax.yaxis.set_tick_params(labelleft=True)
        pair = planner_label(result.tests[tests[0]].planner)  # H2: first- vs second-listed
        ax.set_title(title.format(pair=pair), size=9)
        # Colours under their own panel: inside it would hide the lines.
        handles = [Line2D([], [], color=c, marker="o", markersize=4, label=cell)
                   for cell, c in colours.items()]  # fmt: skip
        ax.legend(handles=handles, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14),
                  ncol=2, title="colour", title_fontsize=7)  # fmt: skip
    present = {_outcome(result.tests[i]) for _, tests in panels for i in tests}
    styles = [Line2D([], [], color="black", linestyle=style, label=f"outcome: {name}")
              for name, _, style in OUTCOME_STYLES if (name, style) in present]  # fmt: skip
    styles.append(Line2D([], [], color=TARGET_COLOUR, linestyle=TARGET_LINE, linewidth=1,
                         label=f"target power {TARGET_POWER}"))  # fmt: skip
    fig.legend(handles=styles, loc="outside lower center", ncol=len(styles), fontsize=8,
               title="line style", title_fontsize=8)  # fmt: skip
    fig.suptitle(f"{result.runs} simulated studies per n · observer {result.observer} · seed "
                 f"{result.seed}", size=9)  # fmt: skip
    fig.text(0.5, 0.55, "SIMULATED DATA", ha="center", va="center", rotation=20, fontsize=44,
             fontweight="bold", color="#c0392b", alpha=0.18, gid="simulated",
             zorder=10)  # fmt: skip
    return fig


def power_png(result: PowerResult) -> bytes:
    """The power figure as PNG bytes."""
    buffer = io.BytesIO()
    power_figure(result).savefig(buffer, format="png", dpi=DPI)
    return buffer.getvalue()
