"""A power simulation's result as text: power.csv's rows and the command's table."""

from __future__ import annotations

import math
from typing import Any

from app.experimenter.labels import effect_sentence
from app.experimenter.power.result import ALPHA, PowerResult


def power_rows(result: PowerResult) -> list[dict[str, Any]]:
    """power.csv rows: one per test and n."""
    rows = []
    for i, test in enumerate(result.tests):
        for j, n in enumerate(result.ns):
            rows.append(
                {
                    **test.to_dict(),
                    "n": n,
                    "power": result.power[i, j],
                    "power_holm": result.power_holm[i, j],
                    "mean_effect_size": result.effect[i, j],
                    "runs": result.runs,
                }
            )
    return rows


def effect_sign(result: PowerResult) -> str:
    """The effect's sign in one sentence, naming H1's first block and H2's first planner (the
    study's first-listed) as the result's tests name them."""
    first = {
        t.hypothesis: (t.block if t.hypothesis == "H1" else t.planner).split(" vs ")[0]
        for t in result.tests
        if t.hypothesis in ("H1", "H2")
    }
    return effect_sentence(first.get("H1"), first.get("H2"))


def format_power(result: PowerResult) -> str:
    """A plain-text table: one line per test, its power at each n, and its mean effect size
    (rank-biserial) at the largest n, its sign explained (``effect_sign``)."""
    name_width = max(len(t.label) for t in result.tests) if result.tests else 10
    head = (
        f"{'test':<{name_width}}"
        + "".join(f"{'n=' + str(n):>8}" for n in result.ns)
        + f"{'effect':>9}"
    )
    lines = [
        f"power: share of {result.runs} simulated studies with p < {ALPHA} (observer "
        f"{result.observer}, seed {result.seed}; {result.simulated} simulated participants in "
        f"{result.seconds:.1f} s, {result.participants_per_second:.0f} per second); effect: "
        "the mean over the simulated studies at the largest n.",
        effect_sign(result),
        head,
    ]

    def cell(value: float, width: int) -> str:
        return f"{'-' if math.isnan(value) else f'{value:.2f}':>{width}}"

    for i, test in enumerate(result.tests):
        values = "".join(cell(v, 8) for v in result.power[i])
        lines.append(f"{test.label:<{name_width}}{values}{cell(result.effect[i, -1], 9)}")
    return "\n".join(lines)
