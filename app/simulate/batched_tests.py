"""The analysis's tests of many simulated studies at once, with the analysis's p-values.

``study_tests`` runs the analysis's own test functions on one study's rows (the reference);
``batch_tests`` gives the same results for R studies from their arrays, testing the rows scipy
tests alike in one vectorised call (``wilcoxon_rows``, ``mann_whitney_rows``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

from app.experimenter import analysis
from app.simulate.power_study import StudyMotions

# scipy's wilcoxon (method "auto") tests up to this many pairs with ties or zeros exhaustively.
PERMUTATION_MAX_PAIRS = 13
WILCOXON_EXACT_MAX_PAIRS = 50  # above it scipy's wilcoxon is always the normal approximation
MANN_WHITNEY_EXACT_MAX = 8  # both groups larger: scipy's mannwhitneyu is the normal approximation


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
class Cells:
    """Which motions form each cell of the tests (boolean masks over the motions)."""

    blocks: tuple[str, ...]  # H1's two blocks, least cluttered first
    planners: tuple[str, ...]  # the definition's order, as the analysis compares them
    mask: dict[tuple[str, str], np.ndarray]  # (block, planner) -> (M,) bool


def cells_of(motions: StudyMotions) -> Cells:
    blocks = tuple(dict.fromkeys(k[0] for k in motions.keys))
    present = {k[2] for k in motions.keys}
    planners = tuple(p for p in motions.planner_order if p in present)
    planners += tuple(sorted(present - set(planners)))
    key_block = np.array([k[0] for k in motions.keys])
    key_planner = np.array([k[2] for k in motions.keys])
    mask = {(b, p): (key_block == b) & (key_planner == p) for b in blocks for p in planners}
    ordered = tuple(b for b in motions.xi_order if b in blocks)
    return Cells(blocks=ordered, planners=planners, mask=mask)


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
    cells: Cells | None = None,
    *,
    first: np.ndarray | None = None,
) -> list[tuple[analysis.TestResult, ...]]:
    """``study_tests`` of each of R simulated studies, from their arrays: the same test
    functions on the same values, without building the rows (``first``: the first rank's
    distances, whose tests run when given, as the analysis runs them when the rows have them).

    Shape: scores, correct, first (R, n, M, S) -> R tuples of tests.
    """
    cells = cells or cells_of(motions)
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
