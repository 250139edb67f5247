"""The paper's analysis of the rankings, and two models it did not fit.

Input: the export's ``responses`` frame (one row per ranking, the columns of ``responses.csv``)
and its ``participants`` frame (participant_id, kind, status, excluded). Pure: no database, no
web framework; every statistic is the scipy/statsmodels function called on the selected rows.

- Selection (``Selection``): by default completed live participants who are not excluded, and no
  practice rows; switches add pilots, simulated, excluded and not-completed participants.
- Descriptives per block x planner x section: rankings, participants, top-1 accuracy with a 95 %
  Wilson interval, mean and median rank-distance score, mean balanced distance per rank position.
- The paper's tests, each on three outcomes: the balanced distance of the rank-1 guess ("first
  rank", the paper's reading: it reports its tests "for the first rank"), the whole
  rank-distance score, and top-1 correctness. Shapiro-Wilk on the scores; H1 (clutter)
  Mann-Whitney U, uncluttered vs cluttered rankings per planner and section (it treats rankings
  as independent, as the paper did); H2 (planner) Wilcoxon signed-rank paired per participant
  per block and section, on participant means, the definition's first-listed planner vs its
  second-listed.
- Added, not in the paper: H1 within subjects (every participant sees both blocks), Wilcoxon
  signed-rank on participant means, uncluttered vs cluttered, per planner and section; a linear
  mixed model of the score and a logistic mixed model of top-1 correctness (variational Bayes),
  participant and target as crossed random intercepts, the cut fraction (how much of the
  motion was seen) as a covariate where it varies.
- Holm's correction runs over each family: all H1 tests (both designs, every outcome), and all
  H2 tests.

Effect sizes are rank-biserial correlations, oriented so that a positive value means the *first*
named condition (``a`` in "a vs b") has the higher values: worse for the score and the first
rank, better for top-1 accuracy (``AnalysisResult.effect_sign`` says so in one sentence):

- Mann-Whitney (independent samples a, b): r = 2 U_a / (n_a n_b) - 1 = P(a > b) - P(a < b),
  ties counting one half; U_a is scipy's statistic for ``mannwhitneyu(a, b)``.
- Wilcoxon signed-rank (pairs, d = a - b, zero differences dropped): r = (T+ - T-) / (T+ + T-),
  T+ and T- the sums of the ranks of |d| over positive and negative d (Kerby's matched-pairs
  rank-biserial correlation); scipy's two-sided statistic is min(T+, T-).
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import pandas as pd
from scipy import stats
from statsmodels.stats.proportion import proportion_confint

from app.experimenter.labels import effect_sentence

MAX_CROSSED_ROWS = 20_000  # the crossed linear fit holds rows x (participants + targets) floats
# Above this many rankings (about 800 participants of the default study) the mixed models are
# not fitted: statsmodels' fits then take many minutes and gigabytes (the logistic one's
# variational optimiser over thousands of random effects); responses.csv has what lme4 needs.
MAX_MODEL_ROWS = 50_000
TOO_MANY = (
    f"not fitted: more than {MAX_MODEL_ROWS} rankings (statsmodels would take many minutes and "
    "gigabytes); fit it from responses.csv with a dedicated mixed-model package"
)
MEAN_DECIMALS = 12  # participant means are compared to this many decimals (see tidy_means)
MIN_N = 3  # fewer observations (or pairs) than this: the test is not run, the row says why
DEFAULT_BLOCKS = ("uncluttered", "cluttered")
ADDED = "added, not in the paper"
RANK_COLUMN = re.compile(r"^balanced_distance_(\d+)$")
FIRST_RANK = "balanced_distance_1"  # the paper's "first rank": the rank-1 guess's distance
TOP1 = "correct_share"  # top-1 correctness as 0/1 (its mean: top-1 accuracy)
# The outcomes of H1 and H2: (column of the rows, Mann-Whitney's name, Wilcoxon's name); the
# score's Mann-Whitney keeps its first name ("Mann-Whitney U"), which analysis.csv has had.
OUTCOMES: tuple[tuple[str, str, str], ...] = (
    ("rank_distance_score", "Mann-Whitney U", "Wilcoxon signed-rank (mean score)"),
    (FIRST_RANK, "Mann-Whitney U (first rank)", "Wilcoxon signed-rank (first rank)"),
    (TOP1, "Mann-Whitney U (top-1 accuracy)", "Wilcoxon signed-rank (top-1 accuracy)"),
)
# Where a test comes from (analysis.csv's origin column).
PAPER = "the paper's test"
PAPER_READING = "the paper's test and reading (first rank)"
INDEPENDENT = "treats rankings as independent, as the paper did"
ADDED_PAIRED = f"{ADDED}: within subjects, paired on participant means"


@dataclass(frozen=True)
class Selection:
    """Which participants' rankings are analysed (practice rows never are)."""

    include_pilots: bool = False
    include_simulated: bool = False
    include_excluded: bool = False
    include_incomplete: bool = False  # active and declined participants, too

    @property
    def words(self) -> str:
        kinds = ["live"] + ["pilot"] * self.include_pilots + ["simulated"] * self.include_simulated
        status = "all statuses" if self.include_incomplete else "completed"
        excluded = "excluded included" if self.include_excluded else "not excluded"
        return f"{', '.join(kinds)} participants; {status}; {excluded}; no practice trials"


@dataclass(frozen=True)
class CellSummary:
    """The rankings of one block x planner x section."""

    block: str
    planner: str
    section: int
    n: int  # rankings
    n_participants: int
    n_correct: int
    accuracy: float  # top-1 accuracy (NaN without rankings)
    accuracy_low: float  # 95 % Wilson interval
    accuracy_high: float
    mean_score: float
    median_score: float
    n_incomplete: int  # rankings without the target (their score sums every rank)
    mean_balanced_distance: tuple[float, ...]  # per rank position 1..N


@dataclass(frozen=True)
class TestResult:
    """One significance test; NaN statistic and p with a note when it could not be run."""

    hypothesis: str  # "normality", "H1", "H2"
    block: str  # a block, "a vs b" (H1) or "all"
    planner: str  # a planner, "a vs b" (H2) or "all"
    section: str  # "1", "2" or "all"
    test: str
    statistic: float
    p_value: float
    n: int  # observations (Shapiro, Mann-Whitney: both groups) or pairs (Wilcoxon)
    effect_size: float = math.nan  # rank-biserial correlation, see the module docstring
    p_holm: float = math.nan  # Holm-adjusted over the hypothesis' family (NaN for normality)
    note: str = ""
    origin: str = PAPER  # the paper's test (and reading), or added (see PAPER, ADDED_PAIRED)

    @property
    def added(self) -> bool:
        return self.origin.startswith(ADDED)


@dataclass(frozen=True)
class ModelTerm:
    name: str
    estimate: float
    ci_low: float
    ci_high: float
    p_value: float = math.nan  # Wald p (linear model); NaN for the variational Bayes fit


@dataclass(frozen=True)
class ModelFit:
    """A mixed-effects model (added, not in the paper); ``terms`` empty and a note if it failed."""

    kind: str  # "mixed linear", "mixed logistic"
    outcome: str
    formula: str
    method: str
    n: int
    n_participants: int
    n_targets: int
    terms: tuple[ModelTerm, ...]
    random_effects: tuple[tuple[str, float], ...]  # (name, standard deviation or variance)
    converged: bool
    note: str = ""

    @property
    def ok(self) -> bool:
        return bool(self.terms)


@dataclass(frozen=True, eq=False)
class AnalysisResult:
    selection: Selection
    blocks: tuple[str, ...]  # compared by H1 (first vs second), or the blocks present
    planners: tuple[str, ...]  # compared by H2 (first vs second), or the planners present
    sections: tuple[int, ...]
    n_rankings: int
    n_participants: int
    rows: pd.DataFrame = field(repr=False)  # the selected, typed rankings
    descriptives: tuple[CellSummary, ...]
    normality: tuple[TestResult, ...]
    h1: tuple[TestResult, ...]
    h2: tuple[TestResult, ...]
    models: tuple[ModelFit, ...]
    notes: tuple[str, ...] = ()
    n_objects: dict[str, int] = field(default_factory=dict)  # per block: its layout's objects
    kinds: tuple[tuple[str, int], ...] = ()  # analysed participants per kind ("live", ...)

    @property
    def tests(self) -> tuple[TestResult, ...]:
        return self.normality + self.h1 + self.h2

    @property
    def effect_sign(self) -> str:
        """The effect's sign in one sentence, naming H1's first block and H2's first planner."""
        return effect_sentence(_two(self.blocks) and self.blocks[0],
                               _two(self.planners) and self.planners[0])  # fmt: skip

    @property
    def only_simulated(self) -> bool:
        """Every analysed participant is a simulated one (figures then say so across them)."""
        return bool(self.kinds) and all(kind == "simulated" for kind, _ in self.kinds)

    def chance(self, block: str) -> float:
        """Top-1 accuracy of random guesses in the block: 1 / its layout's objects (NaN when
        the layout is not known)."""
        n = self.n_objects.get(block, 0)
        return 1 / n if n > 0 else math.nan

    @property
    def empty(self) -> bool:
        return self.n_rankings == 0


# --- selection -----------------------------------------------------------------------------


def _as_bool(values: pd.Series) -> pd.Series:
    """Booleans from bools, 0/1 or the strings a CSV gives ("True", "false", "1", "")."""
    if values.dtype == bool:
        return values
    words = {"true": True, "1": True, "yes": True, "false": False, "0": False, "no": False}

    def one(value: Any) -> bool:
        if isinstance(value, str):
            return words.get(value.strip().lower(), False)
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return False
        return bool(value)

    return values.map(one).astype(bool)


def rank_positions(responses: pd.DataFrame) -> list[int]:
    """The rank positions with a balanced_distance_<k> column, ascending."""
    found = (RANK_COLUMN.match(str(c)) for c in responses.columns)
    return sorted(int(m.group(1)) for m in found if m)


def select_rows(
    responses: pd.DataFrame, participants: pd.DataFrame, selection: Selection = Selection()
) -> pd.DataFrame:
    """The analysed rankings, typed: participants chosen by the switches, practice rows dropped.

    A participant counts by the participants frame (kind, status, excluded); rankings of
    participants it does not list are left out.
    """
    if responses.empty or participants.empty:
        return _typed(responses.iloc[0:0])
    people = participants.copy()
    kinds = {"live"}
    kinds |= {"pilot"} if selection.include_pilots else set()
    kinds |= {"simulated"} if selection.include_simulated else set()
    keep = people["kind"].astype(str).isin(kinds)
    if not selection.include_incomplete:
        keep &= people["status"].astype(str) == "completed"
    if not selection.include_excluded:
        keep &= ~_as_bool(people["excluded"])
    chosen = set(people.loc[keep, "participant_id"].astype(str))
    rows = responses[responses["participant_id"].astype(str).isin(chosen)]
    rows = rows[~_as_bool(rows["is_practice"])]
    return _typed(rows)


def unscored(rows: pd.DataFrame) -> pd.Series:
    """Rankings without a score (the export leaves score and correct empty then)."""
    return pd.to_numeric(rows["rank_distance_score"], errors="coerce").isna()


def _typed(rows: pd.DataFrame) -> pd.DataFrame:
    out = rows.copy()
    out["participant_id"] = out["participant_id"].astype(str)
    out["block"] = out["block"].astype(str)
    out["planner"] = out["planner"].astype(str)
    out["section"] = pd.to_numeric(out["section"]).astype(int)
    out["rank_distance_score"] = pd.to_numeric(out["rank_distance_score"]).astype(float)
    out["correct"] = _as_bool(out["correct"])
    for k in rank_positions(out):
        out[f"balanced_distance_{k}"] = pd.to_numeric(out[f"balanced_distance_{k}"])
    if "target_id" in out:
        layout = out["layout"].astype(str) if "layout" in out else out["block"]
        out["target_key"] = layout + ":" + out["target_id"].astype(str)
    else:
        out["target_key"] = out["block"] + ":" + out["target"].astype(str)
    return out.reset_index(drop=True)


# --- descriptives --------------------------------------------------------------------------


def wilson(successes: int, n: int) -> tuple[float, float]:
    """95 % Wilson interval of a proportion (NaN, NaN without observations)."""
    if n == 0:
        return math.nan, math.nan
    low, high = proportion_confint(successes, n, alpha=0.05, method="wilson")
    return float(low), float(high)


def cell_summaries(rows: pd.DataFrame) -> tuple[CellSummary, ...]:
    """One summary per block x planner x section present in the rows."""
    positions = rank_positions(rows)
    cells = []
    for (block, planner, section), cell in rows.groupby(["block", "planner", "section"]):
        n = len(cell)
        n_correct = int(cell["correct"].sum())
        low, high = wilson(n_correct, n)
        scores = cell["rank_distance_score"].dropna()
        incomplete = 0
        if "rank_distance_complete" in cell:
            incomplete = int((~_as_bool(cell["rank_distance_complete"])).sum())
        cells.append(
            CellSummary(
                block=str(block),
                planner=str(planner),
                section=int(section),
                n=n,
                n_participants=int(cell["participant_id"].nunique()),
                n_correct=n_correct,
                accuracy=n_correct / n if n else math.nan,
                accuracy_low=low,
                accuracy_high=high,
                mean_score=float(scores.mean()) if len(scores) else math.nan,
                median_score=float(scores.median()) if len(scores) else math.nan,
                n_incomplete=incomplete,
                mean_balanced_distance=tuple(
                    float(cell[f"balanced_distance_{k}"].mean()) for k in positions
                ),
            )
        )
    return tuple(cells)


# --- tests ---------------------------------------------------------------------------------


def _scores(rows: pd.DataFrame) -> np.ndarray:
    return rows["rank_distance_score"].dropna().to_numpy(dtype=float)


@dataclass(frozen=True)
class Where:
    """Which comparison a test row belongs to."""

    hypothesis: str
    block: str = "all"
    planner: str = "all"
    section: str = "all"

    def result(self, test: str, n: int, **values: Any) -> TestResult:
        return TestResult(
            origin=str(values.get("origin", PAPER)),
            hypothesis=self.hypothesis,
            block=self.block,
            planner=self.planner,
            section=self.section,
            test=test,
            n=n,
            statistic=float(values.get("statistic", math.nan)),
            p_value=float(values.get("p_value", math.nan)),
            effect_size=float(values.get("effect_size", math.nan)),
            note=str(values.get("note", "")),
        )


def shapiro(values: np.ndarray, where: Where | None = None) -> TestResult:
    """Shapiro-Wilk on the scores (scipy.stats.shapiro)."""
    where = where or Where("normality")
    test, n = "Shapiro-Wilk", len(values)
    if n < MIN_N:
        return where.result(test, n, note=f"too few scores ({n} < {MIN_N})")
    if np.ptp(values) == 0:
        return where.result(test, n, note="all scores are equal")
    result = stats.shapiro(values)
    return where.result(test, n, statistic=result.statistic, p_value=result.pvalue)


def rank_biserial_independent(
    a: Sequence[float] | np.ndarray, b: Sequence[float] | np.ndarray
) -> float:
    """P(a > b) - P(a < b) over all pairs (ties count one half) = 2 U_a / (n_a n_b) - 1."""
    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if len(x) == 0 or len(y) == 0:
        return math.nan
    # U_a from the midranks of the pooled sample: O(n log n), not an n_a x n_b matrix.
    ranks = stats.rankdata(np.concatenate([x, y]))
    u_a = float(ranks[: len(x)].sum()) - len(x) * (len(x) + 1) / 2
    return 2 * u_a / (len(x) * len(y)) - 1


def rank_biserial_paired(differences: Sequence[float] | np.ndarray) -> float:
    """(T+ - T-) / (T+ + T-) over the nonzero differences (ranks of |d|, ties averaged)."""
    d = np.asarray(differences, dtype=float)
    d = d[d != 0]
    if len(d) == 0:
        return math.nan
    ranks = stats.rankdata(np.abs(d))
    plus, minus = ranks[d > 0].sum(), ranks[d < 0].sum()
    return float((plus - minus) / (plus + minus))


def mann_whitney(
    a: np.ndarray, b: np.ndarray, where: Where, test: str = "Mann-Whitney U"
) -> TestResult:
    """Two-sided Mann-Whitney U of a vs b (scipy.stats.mannwhitneyu, its default method)."""
    n = len(a) + len(b)
    if min(len(a), len(b)) < MIN_N:
        note = f"too few scores ({len(a)} vs {len(b)}; each group needs {MIN_N})"
        return where.result(test, n, note=note)
    if np.ptp(np.concatenate([a, b])) == 0:
        return where.result(test, n, note="all scores are equal")
    result = stats.mannwhitneyu(a, b, alternative="two-sided")
    return where.result(
        test,
        n,
        statistic=result.statistic,
        p_value=result.pvalue,
        effect_size=rank_biserial_independent(a, b),
    )


def wilcoxon(a: np.ndarray, b: np.ndarray, where: Where, test: str) -> TestResult:
    """Two-sided Wilcoxon signed-rank of the pairs d = a - b (scipy.stats.wilcoxon defaults:
    zero differences dropped, exact or normal approximation as scipy chooses)."""
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    n = len(d)
    if n < MIN_N:
        return where.result(test, n, note=f"too few participants with both ({n} < {MIN_N})")
    if np.all(d == 0):
        return where.result(test, n, note="every difference is zero")
    with warnings.catch_warnings():  # few pairs with ties: scipy warns, uses the normal approx
        warnings.simplefilter("ignore")
        result = stats.wilcoxon(a, b)
    return where.result(
        test,
        n,
        statistic=result.statistic,
        p_value=result.pvalue,
        effect_size=rank_biserial_paired(d),
    )


def holm_adjust(p_values: Sequence[float] | np.ndarray) -> np.ndarray:
    """Holm's step-down adjusted p-values (NaN stays NaN), as statsmodels' multipletests(
    method="holm") computes them: sorted ascending, p_(i) * (m - i) made non-decreasing, capped
    at 1. Written out because that call runs a full garbage collection every time (95 ms in a
    server's heap), and the power simulation corrects thousands of families.

    Shape: (m,) -> (m,).
    """
    p = np.asarray(p_values, dtype=float)
    out = np.full(p.shape, np.nan)
    index = np.flatnonzero(~np.isnan(p))
    if index.size:
        order = index[np.argsort(p[index], kind="stable")]
        scaled = p[order] * np.arange(len(order), 0, -1)
        out[order] = np.minimum(np.maximum.accumulate(scaled), 1.0)
    return out


def holm(tests: Sequence[TestResult]) -> tuple[TestResult, ...]:
    """The tests with p_holm set: Holm over those with a p-value (NaN stays NaN)."""
    adjusted = holm_adjust([t.p_value for t in tests])
    return tuple(replace(t, p_holm=float(adjusted[i])) for i, t in enumerate(tests))


def _two(names: Sequence[str]) -> tuple[str, str] | None:
    return (str(names[0]), str(names[1])) if len(names) == 2 else None


def compared_blocks(rows: pd.DataFrame, blocks: Sequence[str] | None = None) -> tuple[str, ...]:
    """H1's two blocks: given, else the data's two (least cluttered first: higher xi), else the
    defaults "uncluttered", "cluttered"."""
    if blocks is not None:
        return tuple(blocks)
    present = list(dict.fromkeys(rows["block"]))
    if len(present) != 2:
        return DEFAULT_BLOCKS
    if set(present) == set(DEFAULT_BLOCKS):
        return DEFAULT_BLOCKS
    if "xi" in rows:
        xi = pd.to_numeric(rows["xi"], errors="coerce").groupby(rows["block"]).mean()
        return tuple(sorted(present, key=lambda b: (-float(xi.get(b, 0.0)), b)))
    return tuple(sorted(present))


def compared_planners(rows: pd.DataFrame, planners: Sequence[str] | None = None) -> tuple[str, ...]:
    """H2's two planners: given, else the planners of the (non-practice) rows, sorted."""
    if planners is not None:
        return tuple(planners)
    return tuple(sorted(set(rows["planner"])))


def normality_tests(rows: pd.DataFrame) -> tuple[TestResult, ...]:
    per_cell = [
        shapiro(_scores(cell), Where("normality", str(b), str(p), str(s)))
        for (b, p, s), cell in rows.groupby(["block", "planner", "section"])
    ]
    return (*per_cell, shapiro(_scores(rows)))


def with_outcomes(rows: pd.DataFrame) -> pd.DataFrame:
    """The rows with ``TOP1`` (top-1 correctness as 0.0/1.0) beside ``correct``."""
    return rows.assign(**{TOP1: rows["correct"].astype(float)})


def outcomes(rows: pd.DataFrame) -> tuple[tuple[str, str, str], ...]:
    """The ``OUTCOMES`` the rows have (the first rank needs the balanced_distance_1 column)."""
    return tuple(o for o in OUTCOMES if o[0] in rows)


def _values(rows: pd.DataFrame, column: str) -> np.ndarray:
    return rows[column].dropna().to_numpy(dtype=float)


def _origin(column: str, origin: str) -> str:
    """The paper's origin of a test of `column`: its reading when that is the first rank."""
    return PAPER_READING if column == FIRST_RANK and origin == PAPER else origin


def clutter_tests(
    rows: pd.DataFrame,
    blocks: Sequence[str],
    sections: Sequence[int],
    planners: Sequence[str] = (),
) -> tuple[TestResult, ...]:
    """H1: per planner (those of `planners` first, in its order) and section, the first block
    vs the second, on each outcome: Mann-Whitney U of the rankings (as the paper did), and,
    added, Wilcoxon signed-rank of the participants' means in either block. One Holm family."""
    pair = _two(blocks)
    if pair is None:
        return ()
    first, second = pair
    rows = with_outcomes(rows)
    out = []
    for planner in _in_order(set(rows["planner"]), planners):
        for section in sections:
            cell = rows[(rows["planner"] == planner) & (rows["section"] == section)]
            where = Where("H1", f"{first} vs {second}", planner, str(section))
            for column, test, _ in outcomes(rows):
                a = _values(cell[cell["block"] == first], column)
                b = _values(cell[cell["block"] == second], column)
                origin = f"{_origin(column, PAPER)}; {INDEPENDENT}"
                out.append(replace(mann_whitney(a, b, where, test), origin=origin))
            for column, _, test in outcomes(rows):
                a, b = paired_means(cell, pair, column, by="block")
                out.append(replace(wilcoxon(a, b, where, test), origin=ADDED_PAIRED))
    return holm(out)


def paired_means(
    rows: pd.DataFrame, pair: tuple[str, str], column: str, *, by: str = "planner"
) -> tuple[np.ndarray, np.ndarray]:
    """Per participant with rankings under both values of `by` (the two planners, or the two
    blocks): the mean of `column` under each."""
    means = rows.groupby(["participant_id", by])[column].mean().unstack(by)
    for value in pair:
        if value not in means:
            means[value] = np.nan
    both = means[list(pair)].dropna()
    return (
        tidy_means(both[pair[0]].to_numpy(float)),
        tidy_means(both[pair[1]].to_numpy(float)),
    )


def tidy_means(means: np.ndarray) -> np.ndarray:
    """Means rounded to MEAN_DECIMALS: equal means must compare equal whatever order their
    values were summed in (a difference of 1e-17 is not a difference for the signed-rank test,
    whose zeros and ties decide its method and p). Shape kept."""
    return np.round(np.asarray(means, dtype=float), MEAN_DECIMALS)


def planner_tests(
    rows: pd.DataFrame,
    planners: Sequence[str],
    sections: Sequence[int],
    blocks: Sequence[str] = (),
) -> tuple[TestResult, ...]:
    """H2: per block and section, paired per participant, the first planner vs the second
    (Wilcoxon signed-rank), on participant means of each outcome (score, first rank, top-1)."""
    pair = _two(planners)
    if pair is None:
        return ()
    rows = with_outcomes(rows)
    out = []
    for block in _in_order(set(rows["block"]), blocks):
        for section in sections:
            cell = rows[(rows["block"] == block) & (rows["section"] == section)]
            for column, _, test in outcomes(rows):
                a, b = paired_means(cell, pair, column)
                where = Where("H2", str(block), f"{pair[0]} vs {pair[1]}", str(section))
                out.append(replace(wilcoxon(a, b, where, test), origin=_origin(column, PAPER)))
    return holm(out)


def _in_order(present: Iterable[str], first: Sequence[str]) -> list[str]:
    """The present names, those of `first` first in its order, the rest sorted."""
    present = set(present)
    return [v for v in first if v in present] + sorted(present - set(first))


# --- models (added, not in the paper) ------------------------------------------------------


# A covariate of both models: where the section before the ranking ended, as a share of the
# motion's duration (responses.csv section_end_time_fraction): how much of the motion was seen.
CUT_COVARIATE = "cut_fraction"
CUT_COLUMN = "section_end_time_fraction"


def _cut_covariate(rows: pd.DataFrame) -> tuple[str, str]:
    """(" + cut_fraction" or "", a note): the covariate when it varies within some planner x
    block x section cell (else it adds nothing to the cells' own means, and the fit is singular)."""
    if CUT_COLUMN not in rows:
        return "", f"{CUT_COVARIATE} left out: the rows have no {CUT_COLUMN}"
    cut = pd.to_numeric(rows[CUT_COLUMN], errors="coerce")
    if cut.isna().any():
        return "", f"{CUT_COVARIATE} left out: {int(cut.isna().sum())} ranking(s) without it"
    spread = cut.groupby([rows["planner"], rows["block"], rows["section"]]).agg(np.ptp)
    if spread.max() <= 1e-9:
        return "", (f"{CUT_COVARIATE} left out: the same within every planner x block x section "
                    "(equal exposure)")  # fmt: skip
    return f" + {CUT_COVARIATE}", (
        f"{CUT_COVARIATE}: covariate (exposure), where the section before the ranking ended as a "
        "share of the motion's duration"
    )


def _fixed_part(rows: pd.DataFrame) -> tuple[str, list[str]]:
    """planner x block x section over the factors with two or more levels, plus the cut fraction
    as a covariate (``_cut_covariate``); notes on what was left out."""
    factors, notes = [], []
    for column in ("planner", "block", "section"):
        if rows[column].nunique() >= 2:
            factors.append(f"C({column})")
        else:
            notes.append(f"{column} has one level, left out")
    covariate, note = _cut_covariate(rows)
    return (" * ".join(factors) or "1") + covariate, [*notes, note]


def _failed(kind: str, outcome: str, formula: str, method: str, rows: pd.DataFrame,
            note: str) -> ModelFit:  # fmt: skip
    return ModelFit(kind=kind, outcome=outcome, formula=formula, method=method, n=len(rows),
                    n_participants=int(rows["participant_id"].nunique()) if len(rows) else 0,
                    n_targets=int(rows["target_key"].nunique()) if len(rows) else 0,
                    terms=(), random_effects=(), converged=False, note=note)  # fmt: skip


LINEAR_OPTIMISERS = ("powell", "lbfgs")  # tried in turn; gradient methods alone often stall
VC = {"participant": "0 + C(participant_id)", "target": "0 + C(target_key)"}


def _reference_levels(
    rows: pd.DataFrame, blocks: Sequence[str] = (), planners: Sequence[str] = ()
) -> pd.DataFrame:
    """block and planner as categoricals whose first level (the model's reference) is the
    first of H1's blocks and of H2's planners."""
    out = rows.copy()
    for column, first in (("block", blocks), ("planner", planners)):
        levels = _in_order(set(out[column]), first)
        out[column] = pd.Categorical(out[column], categories=levels)
    if CUT_COLUMN in out:
        out[CUT_COVARIATE] = pd.to_numeric(out[CUT_COLUMN], errors="coerce")
    return out


def linear_model(
    rows: pd.DataFrame, *, blocks: Sequence[str] = (), planners: Sequence[str] = ()
) -> ModelFit:
    """score ~ planner * block * section (+ cut_fraction), random intercepts for participant and
    target.

    statsmodels MixedLM (REML) fits crossed random effects as variance components within one
    group spanning all rows.
    """
    import statsmodels.formula.api as smf

    fixed, notes = _fixed_part(rows) if len(rows) else ("1", [])
    formula = f"rank_distance_score ~ {fixed}"
    kind, method = "mixed linear", "MixedLM, REML; crossed random intercepts (participant, target)"
    data = _reference_levels(rows.dropna(subset=["rank_distance_score"]), blocks, planners)
    if len(data) < 10 or data["participant_id"].nunique() < MIN_N:
        return _failed(kind, "rank-distance score", formula, method, data,
                       "too little data (needs 10 rankings of 3 participants)")  # fmt: skip
    if len(data) > MAX_MODEL_ROWS:
        return _failed(kind, "rank-distance score", formula, method, data, TOO_MANY)
    crossed = len(data) <= MAX_CROSSED_ROWS
    if not crossed:
        method = (
            "MixedLM, REML; random intercept per participant, target as a variance component "
            f"within participants (over {MAX_CROSSED_ROWS} rankings a crossed fit would not fit "
            "in memory)"
        )
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            if crossed:
                model = smf.mixedlm(formula, data.assign(_all=1), groups="_all", vc_formula=VC,
                                    re_formula="0")  # fmt: skip
            else:
                model = smf.mixedlm(formula, data, groups="participant_id",
                                    vc_formula={"target": "0 + C(target_key)"})  # fmt: skip
            fit = model.fit(reml=True, method=list(LINEAR_OPTIMISERS))
        ci = fit.conf_int(alpha=0.05)
        names = list(model.exog_names)
        terms = tuple(
            ModelTerm(n, float(fit.fe_params[n]), float(ci.loc[n, 0]), float(ci.loc[n, 1]),
                      float(fit.pvalues[n]))
            for n in names
        )  # fmt: skip
        random = tuple(
            (f"{name} SD", float(math.sqrt(max(v, 0.0))))
            for name, v in zip(model.exog_vc.names, fit.vcomp, strict=True)
        ) + (("residual SD", float(math.sqrt(fit.scale))),)
        warned = sorted({str(w.message).split("\n")[0] for w in caught})
    except (np.linalg.LinAlgError, ValueError, ZeroDivisionError, IndexError, KeyError) as exc:
        return _failed(kind, "rank-distance score", formula, method, data,
                       "; ".join([*notes, f"the fit failed: {exc}"]))  # fmt: skip
    if any(not math.isfinite(t.estimate) for t in terms):
        note = "the fit gave non-finite estimates (singular design?)"
        return _failed(kind, "rank-distance score", formula, method, data,
                       "; ".join([*notes, note]))  # fmt: skip
    return ModelFit(kind=kind, outcome="rank-distance score", formula=formula, method=method,
                    n=len(data), n_participants=int(data["participant_id"].nunique()),
                    n_targets=int(data["target_key"].nunique()), terms=terms,
                    random_effects=random, converged=bool(fit.converged),
                    note="; ".join([*notes, *warned]))  # fmt: skip


def logistic_model(
    rows: pd.DataFrame, *, blocks: Sequence[str] = (), planners: Sequence[str] = ()
) -> ModelFit:
    """correct ~ planner * block * section (+ cut_fraction; logit), random intercepts for
    participant and target.

    statsmodels BinomialBayesMixedGLM fitted by variational Bayes (fit_vb): the estimates are
    posterior means, the intervals mean +- 1.96 posterior SD, there are no p-values.
    """
    from statsmodels.genmod.bayes_mixed_glm import BinomialBayesMixedGLM

    fixed, notes = _fixed_part(rows) if len(rows) else ("1", [])
    formula = f"correct ~ {fixed}"
    kind = "mixed logistic"
    method = "BinomialBayesMixedGLM, variational Bayes fit (posterior mean +- 1.96 SD)"
    if len(rows) < 10 or rows["participant_id"].nunique() < MIN_N:
        return _failed(kind, "top-1 correct", formula, method, rows,
                       "too little data (needs 10 rankings of 3 participants)")  # fmt: skip
    if len(rows) > MAX_MODEL_ROWS:
        return _failed(kind, "top-1 correct", formula, method, rows, TOO_MANY)
    if rows["correct"].nunique() < 2:
        return _failed(kind, "top-1 correct", formula, method, rows,
                       "every ranking is correct, or none is: nothing to model")  # fmt: skip
    data = _reference_levels(rows.assign(correct=rows["correct"].astype(float)), blocks, planners)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            model = BinomialBayesMixedGLM.from_formula(formula, VC, data)
            fit = model.fit_vb()
        names = list(model.exog_names)
        mean, sd = np.asarray(fit.fe_mean), np.asarray(fit.fe_sd)
        terms = tuple(
            ModelTerm(n, float(m), float(m - 1.96 * s), float(m + 1.96 * s))
            for n, m, s in zip(names, mean, sd, strict=True)
        )
        random = tuple(
            (f"{n} SD", float(math.exp(v)))
            for n, v in zip(model.vcp_names, np.asarray(fit.vcp_mean), strict=True)
        )
        warned = sorted({str(w.message).split("\n")[0] for w in caught})
    except (np.linalg.LinAlgError, ValueError, ZeroDivisionError, IndexError, KeyError) as exc:
        return _failed(kind, "top-1 correct", formula, method, rows,
                       "; ".join([*notes, f"the fit failed: {exc}"]))  # fmt: skip
    if any(not math.isfinite(t.estimate) for t in terms):
        return _failed(kind, "top-1 correct", formula, method, rows,
                       "; ".join([*notes, "the fit gave non-finite estimates"]))  # fmt: skip
    return ModelFit(kind=kind, outcome="top-1 correct", formula=formula, method=method,
                    n=len(rows), n_participants=int(rows["participant_id"].nunique()),
                    n_targets=int(rows["target_key"].nunique()), terms=terms,
                    random_effects=random, converged=True,
                    note="; ".join([*notes, *warned]))  # fmt: skip


# --- everything ----------------------------------------------------------------------------


def analyse(
    responses: pd.DataFrame,
    participants: pd.DataFrame,
    *,
    selection: Selection = Selection(),
    blocks: Sequence[str] | None = None,
    planners: Sequence[str] | None = None,
    models: bool = True,
    n_objects: Mapping[str, int] | None = None,
) -> AnalysisResult:
    """Select, describe, test and (``models``) fit the mixed models.

    ``blocks`` and ``planners`` name H1's and H2's two (the study's order: first vs second);
    ``n_objects`` each block's number of objects (the chance line of top-1 accuracy).
    """
    rows = select_rows(responses, participants, selection)
    notes: list[str] = []
    missing = unscored(rows)
    if missing.any():
        notes.append(f"{int(missing.sum())} ranking(s) without a score left out")
        rows = rows[~missing].reset_index(drop=True)
    if rows.empty:
        notes.append("no rankings match the selection")
    h1_blocks = compared_blocks(rows, blocks)
    h2_planners = compared_planners(rows, planners)
    sections = tuple(sorted(int(s) for s in set(rows["section"])))
    if len(h1_blocks) != 2:
        notes.append(f"H1 needs two blocks, got {list(h1_blocks)}: not tested")
    if not rows.empty and len(h2_planners) != 2:
        notes.append(f"H2 needs two planners, got {list(h2_planners)}: not tested "
                     "(name them with planners=)")  # fmt: skip
    fits: tuple[ModelFit, ...] = ()
    if models:
        levels = {"blocks": h1_blocks, "planners": h2_planners}
        fits = (linear_model(rows, **levels), logistic_model(rows, **levels))
    block_rank = {b: i for i, b in enumerate(_in_order(set(rows["block"]), h1_blocks))}
    planner_rank = {p: i for i, p in enumerate(_in_order(set(rows["planner"]), h2_planners))}

    def order(item: CellSummary | TestResult) -> tuple[int, int, str]:
        last = len(block_rank) + len(planner_rank)  # "all" rows last
        return (block_rank.get(item.block, last), planner_rank.get(item.planner, last),
                str(item.section))  # fmt: skip

    return AnalysisResult(
        selection=selection,
        blocks=h1_blocks,
        planners=h2_planners,
        sections=sections,
        n_rankings=len(rows),
        n_participants=int(rows["participant_id"].nunique()),
        rows=rows,
        descriptives=tuple(sorted(cell_summaries(rows), key=order)),
        normality=tuple(sorted(normality_tests(rows), key=order)) if not rows.empty else (),
        h1=clutter_tests(rows, h1_blocks, sections, h2_planners),
        h2=planner_tests(rows, h2_planners, sections, h1_blocks),
        models=fits,
        notes=tuple(notes),
        n_objects=dict(n_objects or {}),
        kinds=_kinds(rows, participants),
    )


def _kinds(rows: pd.DataFrame, participants: pd.DataFrame) -> tuple[tuple[str, int], ...]:
    """The analysed participants counted per kind, in the participants frame's terms."""
    if rows.empty or "kind" not in participants:
        return ()
    kind = participants.set_index(participants["participant_id"].astype(str))["kind"]
    counts = kind[kind.index.isin(set(rows["participant_id"]))].astype(str).value_counts()
    return tuple(sorted((str(k), int(v)) for k, v in counts.items()))


CSV_COLUMNS = (
    "hypothesis", "block", "planner", "section", "test", "term", "statistic", "p_value",
    "p_holm", "effect_size", "ci_low", "ci_high", "n", "note", "origin",
)  # fmt: skip


def analysis_rows(result: AnalysisResult) -> list[dict[str, Any]]:
    """The rows of analysis.csv: every test, then every model term (statistic = coefficient)."""
    out: list[dict[str, Any]] = []
    for t in result.tests:
        out.append({
            "hypothesis": t.hypothesis, "block": t.block, "planner": t.planner,
            "section": t.section, "test": t.test, "term": "", "statistic": t.statistic,
            "p_value": t.p_value, "p_holm": t.p_holm, "effect_size": t.effect_size,
            "ci_low": math.nan, "ci_high": math.nan, "n": t.n, "note": t.note,
            "origin": t.origin,
        })  # fmt: skip
    for m in result.models:
        head = {"hypothesis": ADDED, "block": "all", "planner": "all", "section": "all",
                "test": m.kind, "p_holm": math.nan, "effect_size": math.nan, "n": m.n,
                "origin": ADDED}  # fmt: skip
        if not m.ok:
            out.append({**head, "term": "", "statistic": math.nan, "p_value": math.nan,
                        "ci_low": math.nan, "ci_high": math.nan,
                        "note": f"{m.method}; {m.note}"})  # fmt: skip
        for term in m.terms:
            out.append({**head, "term": term.name, "statistic": term.estimate,
                        "p_value": term.p_value, "ci_low": term.ci_low, "ci_high": term.ci_high,
                        "note": m.method})  # fmt: skip
    return [{c: row.get(c, "") for c in CSV_COLUMNS} for row in out]


def descriptive_rows(cells: Iterable[CellSummary]) -> list[dict[str, Any]]:
    """The descriptives as flat rows (one column per rank position's mean balanced distance)."""
    out = []
    for c in cells:
        row: dict[str, Any] = {
            "block": c.block, "planner": c.planner, "section": c.section, "n": c.n,
            "n_participants": c.n_participants, "n_correct": c.n_correct,
            "accuracy": c.accuracy, "accuracy_low": c.accuracy_low,
            "accuracy_high": c.accuracy_high, "mean_score": c.mean_score,
            "median_score": c.median_score, "n_incomplete": c.n_incomplete,
        }  # fmt: skip
        for k, value in enumerate(c.mean_balanced_distance, start=1):
            row[f"mean_balanced_distance_{k}"] = value
        out.append(row)
    return out
