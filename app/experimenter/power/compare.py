"""Two power simulations side by side: their tests matched by name, their powers by n."""

from __future__ import annotations

import math
from dataclasses import dataclass

from app.experimenter.power.result import PowerResult, TestKey


@dataclass(frozen=True)
class ComparedTest:
    """One test in two simulations: its power at each n of either (NaN: not run there)."""

    test: TestKey
    power: tuple[tuple[float, float], ...]  # per n of PowerComparison.ns: (first's, second's)
    effect: tuple[float, float]  # mean effect at each simulation's largest n


@dataclass(frozen=True)
class PowerComparison:
    """Two stored simulations side by side (e.g. the same study under two cut rules)."""

    first: PowerResult
    second: PowerResult
    ns: tuple[int, ...]  # every n of either, ascending
    tests: tuple[ComparedTest, ...]  # the first's tests in its order, then the second's others


def compare_power(first: PowerResult, second: PowerResult) -> PowerComparison:
    """Match the two simulations' tests by name and their powers by n (H1 and H2 only)."""
    ns = tuple(sorted(set(first.ns) | set(second.ns)))

    def table(result: PowerResult) -> dict[TestKey, tuple[dict[int, float], float]]:
        return {
            test: (
                {n: float(result.power[i, j]) for j, n in enumerate(result.ns)},
                float(result.effect[i, -1]),
            )
            for i, test in enumerate(result.tests)
            if test.hypothesis != "normality"
        }

    a, b = table(first), table(second)
    missing: tuple[dict[int, float], float] = ({}, math.nan)
    tests = tuple(
        ComparedTest(
            test=test,
            power=tuple(
                (a.get(test, missing)[0].get(n, math.nan), b.get(test, missing)[0].get(n, math.nan))
                for n in ns
            ),
            effect=(a.get(test, missing)[1], b.get(test, missing)[1]),
        )
        for test in dict.fromkeys([*a, *b])
    )
    return PowerComparison(first=first, second=second, ns=ns, tests=tests)
