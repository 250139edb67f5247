"""Top and side views of a layout with each planner's paths (like Fig. 3 of the paper), as PNG.

The top view looks down on the table (robot base frame: x away from the robot, drawn upward;
y to the robot's left, drawn to the left, as a person standing behind the robot sees it). The
side view unrolls each path: horizontal distance travelled from the start against height.
Section cuts are marked on every path.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, no screen needed

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from planners.baxter import OBJECT_SIZE  # noqa: E402
from planners.layouts import Layout  # noqa: E402
from planners.motions import Motion  # noqa: E402

PLANNER_STYLE = {
    "straight_line": {"color": "#888888", "linestyle": "--", "label": "straight line"},
    "potential_field": {"color": "#1f5eea", "linestyle": "-", "label": "potential field"},
    "bodden": {"color": "#d62728", "linestyle": "-", "label": "Bodden et al."},
}
FIGURE_DPI = 150


def _style(planner: str) -> dict:
    return PLANNER_STYLE.get(planner, {"color": "black", "linestyle": ":", "label": planner})


def _legend_once(label: str, shown: set[str]) -> str | None:
    """The label the first time a planner is drawn, then None (one legend entry each)."""
    if label in shown:
        return None
    shown.add(label)
    return label


def plot_layout(
    layout: Layout, motions: Sequence[Motion], out_dir: str | os.PathLike[str]
) -> list[Path]:
    """Write `<layout>-top.png` and `<layout>-side.png`; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    top_path, side_path = out / f"{layout.name}-top.png", out / f"{layout.name}-side.png"
    targets = {m.request.target_id for m in motions}

    fig, ax = plt.subplots(figsize=(7, 6))
    for obj in layout.objects:
        x, y = obj.position[:2]
        is_target = obj.id in targets
        ax.add_patch(
            plt.Rectangle(
                (-y - OBJECT_SIZE / 2, x - OBJECT_SIZE / 2),
                OBJECT_SIZE,
                OBJECT_SIZE,
                facecolor=obj.color,
                edgecolor="black" if is_target else "none",
                linewidth=1.5,
                alpha=0.9 if is_target else 0.5,
            )
        )
        ax.annotate(obj.label, (-y, x + OBJECT_SIZE / 2 + 0.008), ha="center", fontsize=8)
    shown: set[str] = set()
    for motion in motions:
        style = _style(motion.request.planner)
        p = motion.trajectory.p_base_gripper
        label = _legend_once(style["label"], shown)
        ax.plot(-p[:, 1], p[:, 0], color=style["color"], linestyle=style["linestyle"], label=label)
        cuts = [c.index for c in motion.trajectory.cuts]
        ax.plot(-p[cuts, 1], p[cuts, 0], "o", color=style["color"], markersize=3)
    start = motions[0].trajectory.p_base_gripper[0] if motions else None
    if start is not None:
        ax.plot(-start[1], start[0], "k^", label="start (home)")
    ax.set_xlabel("-y (m), robot's right to the right")
    ax.set_ylabel("x (m), away from the robot")
    ax.set_aspect("equal")
    ax.set_title(f"{layout.name}: top view (dots: section cuts)")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(top_path, dpi=FIGURE_DPI)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4))
    shown = set()
    for motion in motions:
        style = _style(motion.request.planner)
        p = motion.trajectory.p_base_gripper
        travelled = np.concatenate(
            [[0.0], np.cumsum(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=1))]
        )
        label = _legend_once(style["label"], shown)
        ax.plot(travelled, p[:, 2], color=style["color"], linestyle=style["linestyle"], label=label)
        cuts = [c.index for c in motion.trajectory.cuts]
        ax.plot(travelled[cuts], p[cuts, 2], "o", color=style["color"], markersize=3)
    if layout.objects:
        ax.axhline(layout.positions[:, 2].mean(), color="#b08454", linewidth=1, label="objects")
    ax.set_xlabel("horizontal distance travelled (m)")
    ax.set_ylabel("height z (m)")
    ax.set_title(f"{layout.name}: side view (dots: section cuts)")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(side_path, dpi=FIGURE_DPI)
    plt.close(fig)
    return [top_path, side_path]


__all__ = ["PLANNER_STYLE", "plot_layout"]
