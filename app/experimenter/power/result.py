"""A power simulation's result: each test's power against sample size, with what produced it.

Stored as JSON (``to_dict``, ``from_dict``) in the study's database and in power.json; the
simulation (``app.simulate.power``) makes it, the Pilot page and ``python -m app power`` show it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.experimenter.labels import planner_label

ALPHA = 0.05
POWER_FORMAT = "power/1"
# What a stored result says of its study besides its hash (the Pilot page compares study files).
STUDY_KEYS = ("study_name", "study_file")


@dataclass(frozen=True)
class TestKey:
    """One test of the analysis, named as analysis.csv names it."""

    hypothesis: str
    block: str
    planner: str
    section: str
    test: str

    @property
    def label(self) -> str:
        planner = planner_label(self.planner)  # display names, as the pages show them
        where = " · ".join(v for v in (self.block, planner) if v != "all")
        section = "all sections" if self.section == "all" else f"section {self.section}"
        return f"{self.hypothesis} {where} {section}: {self.test}".replace("  ", " ")

    def to_dict(self) -> dict[str, str]:
        return {
            "hypothesis": self.hypothesis,
            "block": self.block,
            "planner": self.planner,
            "section": self.section,
            "test": self.test,
        }


@dataclass(frozen=True)
class PowerResult:
    """Power per test and sample size, with everything that produced it.

    Shapes: power, power_holm and effect (tests, ns); power and power_holm are shares of runs in
    [0, 1] (NaN: the test never ran at that n, e.g. too few people; normality tests have no
    Holm p). A positive effect: the first-named condition has the higher (worse) scores.
    """

    ns: tuple[int, ...]
    runs: int
    seed: int
    observer: str
    params: dict[str, Any]
    study_hash: str
    tests: tuple[TestKey, ...]
    power: np.ndarray
    power_holm: np.ndarray
    effect: np.ndarray  # mean effect size (rank-biserial) over the runs with a p; NaN: none
    seconds: float
    simulated: int  # participants simulated in all
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def participants_per_second(self) -> float:
        return self.simulated / self.seconds if self.seconds > 0 else math.inf

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (NaN as None)."""

        def plain(values: np.ndarray) -> list[list[float | None]]:
            return [[None if math.isnan(v) else float(v) for v in row] for row in values]

        return {
            "format": POWER_FORMAT,
            "ns": list(self.ns),
            "runs": self.runs,
            "seed": self.seed,
            "observer": self.observer,
            "params": self.params,
            "alpha": ALPHA,
            "study_hash": self.study_hash,
            "tests": [t.to_dict() for t in self.tests],
            "power": plain(self.power),
            "power_holm": plain(self.power_holm),
            "effect": plain(self.effect),
            "seconds": self.seconds,
            "simulated": self.simulated,
            **self.extra,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PowerResult:
        """Inverse of ``to_dict``; ValueError on a foreign document."""
        if not isinstance(data, dict) or data.get("format") != POWER_FORMAT:
            raise ValueError(f"not a stored power result (format {POWER_FORMAT})")

        def array(values: list[list[float | None]]) -> np.ndarray:
            return np.array(
                [[math.nan if v is None else v for v in row] for row in values], dtype=float
            ).reshape(len(data["tests"]), len(data["ns"]))

        return cls(
            ns=tuple(int(n) for n in data["ns"]),
            runs=int(data["runs"]),
            seed=int(data["seed"]),
            observer=str(data["observer"]),
            params=dict(data["params"]),
            study_hash=str(data["study_hash"]),
            tests=tuple(TestKey(**t) for t in data["tests"]),
            power=array(data["power"]),
            power_holm=array(data["power_holm"]),
            effect=array(data["effect"]),
            seconds=float(data["seconds"]),
            simulated=int(data["simulated"]),
            extra={key: str(data[key]) for key in STUDY_KEYS if data.get(key) is not None},
        )
