"""Power of the study's tests against sample size, from simulated observers, in-process.

``power_curves`` runs ``runs`` simulated studies for each sample size n: n participants, each
watching every (block, target, planner) motion of the study once and ranking after every ranked
section (observers of ``planners.observers``, drawn per person), scored as the export scores
them (``app.experimenter.scores``, with the balanced distance of the rank-1 guess, the paper's
"first rank"), and tested exactly as the analysis tests (its ``normality_tests``,
``clutter_tests`` and ``planner_tests``, on the rows the analysis reads, with the study's block
and planner order: H2 is always the first-listed planner vs the second-listed).
The power of a test is the share of runs with p < ``ALPHA`` (and, beside it, with Holm-corrected
p < ``ALPHA``, Holm over the test's family as the analysis corrects it). The mixed models are left
out: a fit takes seconds, hundreds of runs would take hours.

Rankings for all runs of one n are drawn in one vectorised call; only the tests run per run.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats

from app.experimenter import analysis
from app.experimenter.labels import effect_sentence, planner_label
from app.experimenter.scores import balanced_distance_table
from app.simulate.observers import DEFAULT_MODEL_OBSERVER, OBSERVER_PARAMS, block_camera
from app.study.runtime import MotionKey, StudyRuntime
from planners import ObserverParams, SeenMotion
from planners.observers import simulate_rankings

ALPHA = 0.05
DEFAULT_NS: tuple[int, ...] = (10, 20, 40, 80)
DEFAULT_RUNS = 200
MAX_RUNS = 10_000
MAX_N = 2_000
# Simulated people of one batch (runs x n) held at once: (P, motions, sections, ranks) ints.
MAX_PEOPLE_PER_BATCH = 20_000
POWER_FORMAT = "power/1"
# The observers a power simulation can assume (planners.observers; defaults are named choices
# there), the same as `python -m app simulate`'s.
OBSERVERS: dict[str, ObserverParams] = OBSERVER_PARAMS
DEFAULT_OBSERVER = DEFAULT_MODEL_OBSERVER
# What a stored result says of its study besides its hash (the Pilot page compares study files).
STUDY_KEYS = ("study_name", "study_file")
# scipy's wilcoxon (method "auto") tests up to this many pairs with ties or zeros exhaustively.
PERMUTATION_MAX_PAIRS = 13
WILCOXON_EXACT_MAX_PAIRS = 50  # above it scipy's wilcoxon is always the normal approximation
MANN_WHITNEY_EXACT_MAX = 8  # both groups larger: scipy's mannwhitneyu is the normal approximation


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


@dataclass(frozen=True)
class StudyMotions:
    """The analysed motions of a study as the simulation needs them (practice left out).

    ``keys[m]`` names motion m; ``seen[m]`` what is seen of it before each ranking;
    ``distances[m]`` every object's balanced distance to its target, in the layout's object order
    (Shape: (G_m,)); ``sections`` the ranked sections.
    """

    keys: tuple[MotionKey, ...]
    seen: tuple[SeenMotion, ...]
    distances: tuple[np.ndarray, ...]
    sections: tuple[int, ...]
    xi_order: tuple[str, ...]  # the blocks, as the analysis orders them
    planner_order: tuple[str, ...] = ()  # the definition's planners (H2: first vs second)


def analysed_motions(runtime: StudyRuntime, *, view: str = "3d") -> StudyMotions:
    """Every analysed (block, target, planner) motion, seen up to each ranked cut.

    ``view`` "camera": each block's camera (world frame in the definition) turned into the base
    frame of the motions and layouts.
    """
    definition = runtime.definition
    sections = definition.rank_after_sections
    keys: list[MotionKey] = []
    seen: list[SeenMotion] = []
    distances: list[np.ndarray] = []
    for block in definition.blocks:
        layout = runtime.layouts[block.name]
        camera = block_camera(definition, block.name) if view == "camera" else None
        for target in block.targets:
            table = balanced_distance_table(target, {o.id: o.position for o in layout.objects})
            for planner in definition.planners:
                trajectory = runtime.motion(block.name, target, planner).trajectory
                paths = tuple(
                    trajectory.p_base_gripper[: trajectory.section_slice(s)[1] + 1]
                    for s in sections
                )
                keys.append((block.name, target, planner))
                seen.append(
                    SeenMotion(
                        paths=paths,
                        goals=layout.positions,
                        target=layout.ids.index(target),
                        camera=camera,
                    )
                )
                distances.append(np.array([table[i] for i in layout.ids]))
    return StudyMotions(
        keys=tuple(keys),
        seen=tuple(seen),
        distances=tuple(distances),
        sections=tuple(sections),
        xi_order=tuple(b.name for b in definition.blocks),
        planner_order=tuple(definition.planners),
    )


def score_rankings(rankings: np.ndarray, motions: StudyMotions) -> tuple[np.ndarray, np.ndarray]:
    """The paper's rank-distance score and top-1 correctness of simulated rankings.

    The score sums the balanced distances of the objects ranked before the target (all ranks
    when it is not ranked; the target's own distance is 0), as ``scores.score_with_table``.
    Shape: rankings (P, M, S, K) goal indices -> (scores (P, M, S), correct (P, M, S) bool).
    """
    ranks = np.asarray(rankings)
    if ranks.ndim != 4 or ranks.shape[1] != len(motions.keys):
        raise ValueError(
            f"rankings must have shape (P, {len(motions.keys)}, S, K), got {ranks.shape}"
        )
    width = max(len(d) for d in motions.distances)
    table = np.zeros((len(motions.keys), width))
    for m, d in enumerate(motions.distances):
        table[m, : len(d)] = d
    targets = np.array([s.target for s in motions.seen])
    ranked = np.take_along_axis(table[None, :, None, :], ranks.reshape(*ranks.shape[:3], -1), -1)
    is_target = ranks == targets[None, :, None, None]
    before = np.cumsum(is_target, axis=-1) == 0  # ranks before the target's (all if absent)
    return (ranked * before).sum(axis=-1), is_target[..., 0]


def first_rank_distances(rankings: np.ndarray, motions: StudyMotions) -> np.ndarray:
    """The paper's "first rank": the balanced distance of the rank-1 guess (0 when it is the
    target), as responses.csv's ``balanced_distance_1``.

    Shape: rankings (P, M, S, K) goal indices -> (P, M, S).
    """
    ranks = np.asarray(rankings)
    first = np.empty(ranks.shape[:3])
    for m, d in enumerate(motions.distances):
        first[:, m, :] = d[ranks[:, m, :, 0]]
    return first


def response_frame(
    scores: np.ndarray,
    correct: np.ndarray,
    motions: StudyMotions,
    *,
    first_id: int = 1,
    first: np.ndarray | None = None,
) -> pd.DataFrame:
    """The rows the analysis reads, for one simulated study.

    Shape: scores, correct, first (the first rank's distance, optional) (n, M, S) -> n * M * S
    rows (participant_id, block, planner, section, target_id, rank_distance_score, correct,
    balanced_distance_1 when given).
    """
    n, m, s = scores.shape
    people = np.repeat(np.arange(first_id, first_id + n), m * s)
    motion = np.tile(np.repeat(np.arange(m), s), n)
    keys = np.array(motions.keys, dtype=object)
    columns = {
        "participant_id": [f"S{p:05d}" for p in people],
        "block": keys[motion, 0].astype(str),
        "planner": keys[motion, 2].astype(str),
        "section": np.tile(np.array(motions.sections), n * m),
        "target_id": keys[motion, 1].astype(int),
        "rank_distance_score": scores.reshape(-1),
        "correct": correct.reshape(-1),
    }
    if first is not None:
        columns[analysis.FIRST_RANK] = first.reshape(-1)
    return pd.DataFrame(columns)


def study_tests(rows: pd.DataFrame, motions: StudyMotions) -> tuple[analysis.TestResult, ...]:
    """The analysis's tests of one study's rows (normality, H1, H2), as ``analysis.analyse``
    runs them (the reference ``array_tests`` must agree with)."""
    blocks = analysis.compared_blocks(rows, motions.xi_order)
    planners = analysis.compared_planners(rows, motions.planner_order or None)
    sections = motions.sections
    return (
        *analysis.normality_tests(rows),
        *analysis.clutter_tests(rows, blocks, sections, planners),
        *analysis.planner_tests(rows, planners, sections, blocks),
    )


@dataclass(frozen=True)
class _Cells:
    """Which motions form each cell of the tests (boolean masks over the motions)."""

    blocks: tuple[str, ...]  # H1's two blocks, least cluttered first
    planners: tuple[str, ...]  # the definition's order, as the analysis compares them
    mask: dict[tuple[str, str], np.ndarray]  # (block, planner) -> (M,) bool


def _cells(motions: StudyMotions) -> _Cells:
    blocks = tuple(dict.fromkeys(k[0] for k in motions.keys))
    present = {k[2] for k in motions.keys}
    planners = tuple(p for p in motions.planner_order if p in present)
    planners += tuple(sorted(present - set(planners)))
    key_block = np.array([k[0] for k in motions.keys])
    key_planner = np.array([k[2] for k in motions.keys])
    mask = {(b, p): (key_block == b) & (key_planner == p) for b in blocks for p in planners}
    ordered = tuple(b for b in motions.xi_order if b in blocks)
    return _Cells(blocks=ordered, planners=planners, mask=mask)


def _permutation_rows(d: np.ndarray) -> np.ndarray:
    """Rows whose Wilcoxon p scipy's default ("auto") takes from an exhaustive permutation test:
    at most 13 pairs, with a zero or tied difference (scipy decides this per call; per row here).

    Shape: d (R, n) -> (R,) bool.
    """
    if d.shape[1] > PERMUTATION_MAX_PAIRS:
        return np.zeros(len(d), dtype=bool)
    magnitude = np.sort(np.abs(d), axis=1)
    tied = np.any(np.diff(magnitude, axis=1) == 0, axis=1)
    return tied | np.any(d == 0, axis=1)


def _paired_effects(d: np.ndarray) -> np.ndarray:
    """``analysis.rank_biserial_paired`` of every row. Shape: d (R, n) -> (R,)."""
    ranks = stats.rankdata(np.where(d == 0, np.nan, np.abs(d)), axis=1, nan_policy="omit")
    plus = np.nansum(ranks * (d > 0), axis=1)
    minus = np.nansum(ranks * (d < 0), axis=1)
    with np.errstate(invalid="ignore"):
        return (plus - minus) / (plus + minus)


def _scipy_wilcoxon_method(d: np.ndarray) -> np.ndarray:
    """Per row, the method scipy's default ("auto") picks for rows tested neither one by one
    nor by permutation: "exact" without ties and zeros (up to 50 pairs), else "asymptotic".

    Shape: d (R, n) -> (R,) str.
    """
    magnitude = np.sort(np.abs(d), axis=1)
    plain = ~np.any(np.diff(magnitude, axis=1) == 0, axis=1) & ~np.any(d == 0, axis=1)
    if d.shape[1] > WILCOXON_EXACT_MAX_PAIRS:
        plain[:] = False
    return np.where(plain, "exact", "asymptotic")


def wilcoxon_rows(
    a: np.ndarray, b: np.ndarray, where: analysis.Where, test: str
) -> list[analysis.TestResult]:
    """``analysis.wilcoxon`` of every row pair (a[r], b[r]), with the same p-values, in a few
    vectorised calls: the rows that scipy would test by exhaustive permutation in one
    ``permutation_test`` (scipy's own wilcoxon runs it one sign flip at a time: 1 s a row), the
    others in one ``wilcoxon`` call per method scipy would choose for them (``axis=1``); rows
    the analysis does not test (too few pairs, no difference) get its notes one by one.

    Shape: a, b (R, n).
    """
    d = a - b
    results: list[analysis.TestResult | None] = [None] * len(d)
    tested = ~np.all(d == 0, axis=1) & (d.shape[1] >= analysis.MIN_N)
    for r in np.flatnonzero(~tested):
        results[r] = analysis.wilcoxon(a[r], b[r], where, test)
    batch = _permutation_rows(d) & tested
    effects = _paired_effects(d)

    def store(rows: np.ndarray, statistics: np.ndarray, p_values: np.ndarray) -> None:
        for r, statistic, p_value in zip(rows, statistics, p_values, strict=True):
            results[r] = where.result(test, d.shape[1], statistic=statistic, p_value=p_value,
                                      effect_size=effects[r])  # fmt: skip

    if batch.any():
        d_batch = d[batch]
        # The signed-rank statistic r+ of every sign flip, as scipy's: ranks of |d| without
        # the zero differences, which sign flips leave as they are.
        ranks = stats.rankdata(
            np.where(d_batch == 0, np.nan, np.abs(d_batch)), axis=1, nan_policy="omit"
        )

        def r_plus(flipped: np.ndarray, axis: int = -1) -> np.ndarray:
            return np.nansum(ranks * (np.moveaxis(flipped, axis, -1) > 0), axis=-1)

        permuted = stats.permutation_test(
            (d_batch,),
            r_plus,
            permutation_type="samples",
            vectorized=True,
            alternative="two-sided",
            axis=1,
        )
        r_minus = np.nansum(ranks, axis=1) - permuted.statistic
        store(np.flatnonzero(batch), np.minimum(permuted.statistic, r_minus), permuted.pvalue)
    rest = tested & ~batch
    methods = _scipy_wilcoxon_method(d)
    for method in ("exact", "asymptotic"):
        rows = np.flatnonzero(rest & (methods == method))
        if rows.size:
            found = stats.wilcoxon(a[rows], b[rows], method=method, axis=1)
            store(rows, np.atleast_1d(found.statistic), np.atleast_1d(found.pvalue))
    return [r for r in results if r is not None]


def mann_whitney_rows(
    a: np.ndarray, b: np.ndarray, where: analysis.Where, test: str
) -> list[analysis.TestResult]:
    """``analysis.mann_whitney`` of every row pair (a[r], b[r]), with the same p-values: when
    both groups hold more than 8 values scipy's default is the normal approximation for every
    row, so the rows are tested in one ``mannwhitneyu`` call (``axis=1``); otherwise, and for
    rows without variation (a note), one by one.

    Shape: a (R, n_a), b (R, n_b).
    """
    n_a, n_b = a.shape[1], b.shape[1]
    if min(n_a, n_b) <= MANN_WHITNEY_EXACT_MAX:
        return [analysis.mann_whitney(a[r], b[r], where, test) for r in range(len(a))]
    results: list[analysis.TestResult | None] = [None] * len(a)
    varying = np.ptp(np.concatenate([a, b], axis=1), axis=1) > 0
    for r in np.flatnonzero(~varying):
        results[r] = analysis.mann_whitney(a[r], b[r], where, test)
    rows = np.flatnonzero(varying)
    if rows.size:
        found = stats.mannwhitneyu(a[rows], b[rows], alternative="two-sided",
                                   method="asymptotic", axis=1)  # fmt: skip
        statistics, p_values = np.atleast_1d(found.statistic), np.atleast_1d(found.pvalue)
        for r, statistic, p_value in zip(rows, statistics, p_values, strict=True):
            # The rank-biserial correlation from U_a, as rank_biserial_independent has it.
            effect = 2 * statistic / (n_a * n_b) - 1
            results[r] = where.result(test, n_a + n_b, statistic=statistic, p_value=p_value,
                                      effect_size=effect)  # fmt: skip
    return [r for r in results if r is not None]


def _outcome_values(
    scores: np.ndarray, correct: np.ndarray, first: np.ndarray | None
) -> list[tuple[np.ndarray, str, str]]:
    """The analysis' ``OUTCOMES`` as arrays: (values, Mann-Whitney's name, Wilcoxon's name)."""
    arrays = {
        "rank_distance_score": scores,
        analysis.FIRST_RANK: first,
        analysis.TOP1: correct.astype(float),
    }
    return [
        (values, mann_whitney, wilcoxon)
        for column, mann_whitney, wilcoxon in analysis.OUTCOMES
        if (values := arrays[column]) is not None
    ]


def batch_tests(
    scores: np.ndarray,
    correct: np.ndarray,
    motions: StudyMotions,
    cells: _Cells | None = None,
    *,
    first: np.ndarray | None = None,
) -> list[tuple[analysis.TestResult, ...]]:
    """``study_tests`` of each of R simulated studies, from their arrays: the same test
    functions on the same values, without building the rows (``first``: the first rank's
    distances, whose tests run when given, as the analysis runs them when the rows have them).

    Shape: scores, correct, first (R, n, M, S) -> R tuples of tests.
    """
    cells = cells or _cells(motions)
    runs = scores.shape[0]
    sections = motions.sections
    col = {section: i for i, section in enumerate(sections)}
    where = analysis.Where
    outcomes = _outcome_values(scores, correct, first)
    per_run: list[list[analysis.TestResult]] = [[] for _ in range(runs)]
    for r in range(runs):
        for b in sorted(cells.blocks):
            for p in cells.planners:
                if cells.mask[(b, p)].any():
                    for s in sorted(sections):
                        values = scores[r][:, cells.mask[(b, p)], col[s]].reshape(-1)
                        per_run[r].append(
                            analysis.shapiro(values, where("normality", b, p, str(s)))
                        )
        per_run[r].append(analysis.shapiro(scores[r].reshape(-1)))

    def means(values: np.ndarray, block: str, planner: str, section: int) -> np.ndarray:
        """Each participant's mean in one cell, per run. Shape: (R, n, M, S) -> (R, n)."""
        return analysis.tidy_means(values[:, :, cells.mask[(block, planner)], col[section]]
                                   .mean(axis=2))  # fmt: skip

    if len(cells.blocks) == 2:
        first_block, second_block = cells.blocks
        h1: list[list[analysis.TestResult]] = [[] for _ in range(runs)]
        for p in cells.planners:
            for s in sections:
                place = where("H1", f"{first_block} vs {second_block}", p, str(s))
                for values, test, _ in outcomes:
                    x = values[:, :, cells.mask[(first_block, p)], col[s]].reshape(runs, -1)
                    y = values[:, :, cells.mask[(second_block, p)], col[s]].reshape(runs, -1)
                    for r, result in enumerate(mann_whitney_rows(x, y, place, test)):
                        h1[r].append(result)
                for values, _, test in outcomes:
                    x, y = means(values, first_block, p, s), means(values, second_block, p, s)
                    for r, result in enumerate(wilcoxon_rows(x, y, place, test)):
                        h1[r].append(result)
        for r in range(runs):
            per_run[r].extend(analysis.holm(h1[r]))
    if len(cells.planners) == 2:
        p0, p1 = cells.planners
        h2: list[list[analysis.TestResult]] = [[] for _ in range(runs)]
        for b in cells.blocks:
            for s in sections:
                place = where("H2", b, f"{p0} vs {p1}", str(s))
                for values, _, test in outcomes:
                    x, y = means(values, b, p0, s), means(values, b, p1, s)
                    for r, result in enumerate(wilcoxon_rows(x, y, place, test)):
                        h2[r].append(result)
        for r in range(runs):
            per_run[r].extend(analysis.holm(h2[r]))
    return [tuple(tests) for tests in per_run]


def _key(test: analysis.TestResult) -> TestKey:
    return TestKey(test.hypothesis, test.block, test.planner, test.section, test.test)


def _check_ns(ns: Sequence[int]) -> tuple[int, ...]:
    values = tuple(ns)
    if not values:
        raise ValueError("give at least one sample size n")
    for n in values:
        if isinstance(n, bool) or not isinstance(n, int | np.integer):
            raise ValueError(f"every sample size must be an integer, got {n!r}")
        if not 2 <= n <= MAX_N:
            raise ValueError(f"every sample size must lie in 2..{MAX_N}, got {n}")
    if len(set(values)) != len(values):
        raise ValueError(f"sample sizes must differ, got {list(values)}")
    return tuple(sorted(int(n) for n in values))


def power_curves(
    runtime: StudyRuntime,
    *,
    ns: Sequence[int] = DEFAULT_NS,
    runs: int = DEFAULT_RUNS,
    seed: int = 0,
    observer: str = DEFAULT_OBSERVER,
    params: ObserverParams | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> PowerResult:
    """Share of ``runs`` simulated studies in which each test finds p < ALPHA, per n in ``ns``.

    ``observer`` names one of ``OBSERVERS`` (``params``, if given, replaces its parameters);
    ``progress(done, total)`` is called after every run.
    """
    if observer not in OBSERVERS:
        raise ValueError(
            f"unknown observer {observer!r}; the observers are: {', '.join(OBSERVERS)}"
        )
    ns = _check_ns(ns)
    if isinstance(runs, bool) or not isinstance(runs, int | np.integer):
        raise ValueError(f"runs must be an integer, got {runs!r}")
    if not 1 <= runs <= MAX_RUNS:
        raise ValueError(f"runs must lie in 1..{MAX_RUNS}, got {runs}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    params = params if params is not None else OBSERVERS[observer]
    if not isinstance(params, ObserverParams):
        raise ValueError(f"params must be ObserverParams, got {type(params).__name__}")
    motions = analysed_motions(runtime, view=params.view)
    size = runtime.definition.ranking_size
    rng = np.random.default_rng(seed)
    started = time.perf_counter()
    cells = _cells(motions)
    order: dict[TestKey, int] = {}
    # (test, n) -> [runs with p < ALPHA, runs with Holm p < ALPHA, runs with a Holm p]
    hits: dict[tuple[TestKey, int], list[int]] = {}
    effects: dict[tuple[TestKey, int], list[float]] = {}
    done, total = 0, runs * len(ns)
    for column, n in enumerate(ns):
        per_batch = max(1, MAX_PEOPLE_PER_BATCH // n)
        for first in range(0, runs, per_batch):
            batch = min(per_batch, runs - first)
            rankings = simulate_rankings(motions.seen, params, batch * n, rng, size=size)
            scores, correct = score_rankings(rankings, motions)
            first_ranks = first_rank_distances(rankings, motions)
            shape = (batch, n, *scores.shape[1:])
            tested = batch_tests(scores.reshape(shape), correct.reshape(shape), motions, cells,
                                 first=first_ranks.reshape(shape))  # fmt: skip
            for run_tests in tested:
                for test in run_tests:
                    key = _key(test)
                    order.setdefault(key, len(order))
                    if not math.isnan(test.p_value):
                        counts = hits.setdefault((key, column), [0, 0, 0])
                        counts[0] += test.p_value < ALPHA
                        if not math.isnan(test.p_holm):
                            counts[1] += test.p_holm < ALPHA
                            counts[2] += 1
                        if not math.isnan(test.effect_size):
                            effects.setdefault((key, column), []).append(test.effect_size)
                done += 1
                if progress is not None:
                    progress(done, total)
    tests = tuple(sorted(order, key=order.__getitem__))
    power = np.full((len(tests), len(ns)), math.nan)
    power_holm = np.full_like(power, math.nan)
    effect = np.full_like(power, math.nan)
    for (key, column), values in effects.items():
        effect[order[key], column] = float(np.mean(values))
    for (key, column), (significant, holm_significant, corrected) in hits.items():
        power[order[key], column] = significant / runs  # a run without a p counts as no
        if corrected:
            power_holm[order[key], column] = holm_significant / runs
    return PowerResult(
        ns=ns,
        runs=int(runs),
        seed=int(seed),
        observer=observer,
        params={
            "model": params.model,
            "view": params.view,
            "beta_median": params.beta_median,
            "beta_spread": params.beta_spread,
            "lapse_rate": params.lapse_rate,
            "temperature": params.temperature,
        },
        study_hash=runtime.definition.hash,
        tests=tests,
        power=power,
        power_holm=power_holm,
        effect=effect,
        seconds=time.perf_counter() - started,
        simulated=runs * sum(ns),
        extra={"study_name": runtime.definition.name, "study_file": runtime.definition.source},
    )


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
