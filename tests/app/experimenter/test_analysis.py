"""The analysis against scipy/statsmodels called directly on the same rows, on hand-built and
random frames: selection, descriptives, Wilson, Shapiro, Mann-Whitney, Wilcoxon, Holm,
rank-biserial, too little data, the models and the analysis.csv rows."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.proportion import proportion_confint

from app.experimenter import analysis
from app.experimenter.analysis import Selection, analyse, analysis_rows
from tests.support.analysis_data import participant_row, random_study, ranking_row


@pytest.fixture(scope="module")
def study() -> tuple[pd.DataFrame, pd.DataFrame]:
    return random_study(seed=7, n_participants=16)


@pytest.fixture(scope="module")
def result(study: tuple[pd.DataFrame, pd.DataFrame]) -> analysis.AnalysisResult:
    return analyse(*study)


def _cell(rows: pd.DataFrame, block: str, planner: str, section: int) -> pd.DataFrame:
    return rows[
        (rows["block"] == block)
        & (rows["planner"] == planner)
        & (rows["section"] == section)
        & ~rows["is_practice"]
    ]


# --- selection ---------------------------------------------------------------------------


def _people_frames() -> tuple[pd.DataFrame, pd.DataFrame]:
    people = [
        participant_row("live"),
        participant_row("pilot", kind="pilot"),
        participant_row("sim", kind="simulated"),
        participant_row("excl", excluded=True),
        participant_row("active", status="in_progress"),
        participant_row("declined", status="declined"),
    ]
    rows = [ranking_row(p["participant_id"], kind=p["kind"]) for p in people]
    rows.append(ranking_row("live", practice=True, planner="straight_line"))
    rows.append(ranking_row("nobody"))  # not in the participants frame
    return pd.DataFrame(rows), pd.DataFrame(people)


@pytest.mark.parametrize(
    ("selection", "expected"),
    [
        (Selection(), {"live"}),
        (Selection(include_pilots=True), {"live", "pilot"}),
        (Selection(include_simulated=True), {"live", "sim"}),
        (Selection(include_excluded=True), {"live", "excl"}),
        (Selection(include_incomplete=True), {"live", "active", "declined"}),
        (
            Selection(True, True, True, True),
            {"live", "pilot", "sim", "excl", "active", "declined"},
        ),
    ],
)
def test_the_switches_choose_the_participants(selection: Selection, expected: set[str]) -> None:
    responses, people = _people_frames()
    rows = analysis.select_rows(responses, people, selection)
    assert set(rows["participant_id"]) == expected
    assert not rows["is_practice"].any()  # practice rows never


def test_selection_reads_csv_strings() -> None:
    responses, people = _people_frames()
    responses = responses.astype({"is_practice": str, "correct": str})
    people = people.astype({"excluded": str})
    rows = analysis.select_rows(responses, people)
    assert list(rows["participant_id"]) == ["live"]
    assert rows["correct"].dtype == bool and rows["correct"].all()


# --- descriptives ------------------------------------------------------------------------


def test_descriptives_match_pandas_and_wilson(
    study: tuple[pd.DataFrame, pd.DataFrame], result: analysis.AnalysisResult
) -> None:
    responses, _ = study
    assert len(result.descriptives) == 2 * 2 * 2
    assert [c.block for c in result.descriptives[:4]] == ["uncluttered"] * 4
    for c in result.descriptives:
        cell = _cell(responses, c.block, c.planner, c.section)
        assert c.n == len(cell)
        assert c.n_participants == cell["participant_id"].nunique() == 16
        assert c.n_correct == int(cell["correct"].sum())
        assert c.accuracy == pytest.approx(cell["correct"].mean())
        low, high = proportion_confint(c.n_correct, c.n, alpha=0.05, method="wilson")
        assert (c.accuracy_low, c.accuracy_high) == pytest.approx((low, high))
        assert c.mean_score == pytest.approx(cell["rank_distance_score"].mean())
        assert c.median_score == pytest.approx(cell["rank_distance_score"].median())
        assert c.n_incomplete == int((~cell["rank_distance_complete"]).sum())
        assert c.mean_balanced_distance == pytest.approx(
            [cell[f"balanced_distance_{k}"].mean() for k in range(1, 6)]
        )


def test_wilson_by_hand() -> None:
    # 8 of 10: p = 0.8, z = 1.959964; centre (p + z^2/2n) / (1 + z^2/n)
    z = stats.norm.ppf(0.975)
    n, p = 10, 0.8
    centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z / (1 + z**2 / n) * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
    assert analysis.wilson(8, 10) == pytest.approx((centre - half, centre + half))
    assert all(math.isnan(v) for v in analysis.wilson(0, 0))


# --- tests -------------------------------------------------------------------------------


def test_shapiro_per_cell_and_overall(
    study: tuple[pd.DataFrame, pd.DataFrame], result: analysis.AnalysisResult
) -> None:
    responses, _ = study
    assert len(result.normality) == 9
    for t in result.normality[:-1]:
        scores = _cell(responses, t.block, t.planner, int(t.section))["rank_distance_score"]
        expected = stats.shapiro(scores.to_numpy())
        assert (t.statistic, t.p_value) == pytest.approx((expected.statistic, expected.pvalue))
        assert math.isnan(t.p_holm)
    overall = result.normality[-1]
    analysed = responses[~responses["is_practice"]]["rank_distance_score"].to_numpy()
    assert (overall.block, overall.planner, overall.section) == ("all", "all", "all")
    assert overall.statistic == pytest.approx(stats.shapiro(analysed).statistic)
    assert overall.n == len(analysed)


H1_MANN_WHITNEY = {
    "Mann-Whitney U": "rank_distance_score",
    "Mann-Whitney U (first rank)": "balanced_distance_1",
    "Mann-Whitney U (top-1 accuracy)": "correct",
}
WILCOXON = {
    "Wilcoxon signed-rank (mean score)": "rank_distance_score",
    "Wilcoxon signed-rank (first rank)": "balanced_distance_1",
    "Wilcoxon signed-rank (top-1 accuracy)": "correct",
}


def test_h1_is_mann_whitney_with_holm(
    study: tuple[pd.DataFrame, pd.DataFrame], result: analysis.AnalysisResult
) -> None:
    responses, _ = study
    assert result.blocks == ("uncluttered", "cluttered")
    assert len(result.h1) == 2 * 2 * 6  # planner x section x (3 outcomes x 2 designs)
    mann_whitney = [t for t in result.h1 if t.test.startswith("Mann-Whitney")]
    assert len(mann_whitney) == 12
    for t in mann_whitney:
        column = H1_MANN_WHITNEY[t.test]
        a = _cell(responses, "uncluttered", t.planner, int(t.section))[column].astype(float)
        b = _cell(responses, "cluttered", t.planner, int(t.section))[column].astype(float)
        expected = stats.mannwhitneyu(a, b, alternative="two-sided")
        assert t.block == "uncluttered vs cluttered"
        assert (t.statistic, t.p_value) == pytest.approx((expected.statistic, expected.pvalue))
        assert t.effect_size == pytest.approx(2 * expected.statistic / (len(a) * len(b)) - 1)
        assert t.n == len(a) + len(b)
        assert t.origin.endswith("treats rankings as independent, as the paper did")
        assert not t.added
    # One family: every H1 test, both designs and every outcome.
    holm = multipletests([t.p_value for t in result.h1], method="holm")[1]
    assert [t.p_holm for t in result.h1] == pytest.approx(list(holm))
    scores = [t for t in mann_whitney if t.test == "Mann-Whitney U"]
    assert all(t.effect_size < 0 for t in scores)  # the cluttered block scores worse


def test_h2_is_wilcoxon_on_participant_means_with_holm(
    study: tuple[pd.DataFrame, pd.DataFrame], result: analysis.AnalysisResult
) -> None:
    responses, _ = study
    assert result.planners == ("bodden", "potential_field")
    assert len(result.h2) == 2 * 2 * 3  # block x section x (score, first rank, top-1)
    for t in result.h2:
        assert t.planner == "bodden vs potential_field"
        column = WILCOXON[t.test]
        cells = [_cell(responses, t.block, p, int(t.section)) for p in result.planners]
        a, b = (c.groupby("participant_id")[column].mean().sort_index() for c in cells)
        expected = stats.wilcoxon(a.to_numpy(float), b.to_numpy(float))
        assert (t.statistic, t.p_value) == pytest.approx((expected.statistic, expected.pvalue))
        assert t.n == 16
        d = a.to_numpy(float) - b.to_numpy(float)
        assert t.effect_size == pytest.approx(analysis.rank_biserial_paired(d))
    holm = multipletests([t.p_value for t in result.h2], method="holm")[1]
    assert [t.p_holm for t in result.h2] == pytest.approx(list(holm))


# statsmodels' Holm collects garbage on every call (about 0.1 s): few examples, all shapes.
@settings(max_examples=30, deadline=None)
@given(
    st.lists(
        st.one_of(st.floats(0.0, 1.0), st.sampled_from([0.0, 0.01, 0.05, 0.5, 1.0])),
        min_size=1,
        max_size=30,
    )
)
def test_holm_adjust_is_statsmodels_holm(p_values: list[float]) -> None:
    expected = multipletests(p_values, method="holm")[1]
    np.testing.assert_allclose(analysis.holm_adjust(p_values), expected, rtol=1e-12, atol=0)


def test_holm_skips_missing_p_values() -> None:
    where = analysis.Where("H1")
    tests = [where.result("t", 5, p_value=p) for p in (0.01, math.nan, 0.04, 0.03)]
    adjusted = [t.p_holm for t in analysis.holm(tests)]
    expected = multipletests([0.01, 0.04, 0.03], method="holm")[1]
    assert adjusted[0] == pytest.approx(expected[0]) and math.isnan(adjusted[1])
    assert adjusted[2:] == pytest.approx(list(expected[1:]))


def test_rank_biserial_by_hand() -> None:
    # a = [1, 2, 3], b = [2, 4]: pairs a>b: (3,2) = 1; a<b: (1,2), (1,4), (2,4), (3,4) = 4;
    # tie (2,2). r = (1 - 4) / 6 = -0.5; scipy's U_a = 1 + 0.5 = 1.5 -> 2*1.5/6 - 1 = -0.5.
    a, b = [1.0, 2.0, 3.0], [2.0, 4.0]
    assert analysis.rank_biserial_independent(a, b) == pytest.approx(-0.5)
    u = stats.mannwhitneyu(a, b).statistic
    assert 2 * u / 6 - 1 == pytest.approx(-0.5)
    # d = [1, -2, 3, 0]: zero dropped, ranks of |d| = 1, 2, 3; T+ = 4, T- = 2 -> r = 1/3.
    assert analysis.rank_biserial_paired([1.0, -2.0, 3.0, 0.0]) == pytest.approx(1 / 3)
    assert analysis.rank_biserial_paired([2.0, 1.0]) == 1.0
    assert math.isnan(analysis.rank_biserial_paired([0.0, 0.0]))


def test_too_little_data_gives_rows_with_notes_not_errors() -> None:
    rows = [
        ranking_row("p1", block="uncluttered", planner="a", score=0.0),
        ranking_row("p1", block="cluttered", planner="a", score=1.0),
        ranking_row("p1", block="uncluttered", planner="b", score=0.5),
        ranking_row("p2", block="cluttered", planner="b", score=1.5),
    ]
    people = pd.DataFrame([participant_row("p1"), participant_row("p2")])
    result = analyse(pd.DataFrame(rows), people)
    assert result.h1 and result.h2 and result.normality
    for t in result.h1 + result.h2 + result.normality[:-1]:
        assert math.isnan(t.statistic) and math.isnan(t.p_value) and t.note, t
    assert all(not m.ok and m.note for m in result.models)
    assert {r["test"] for r in analysis_rows(result)} >= {"mixed linear", "mixed logistic"}


def test_equal_scores_and_zero_differences_are_noted() -> None:
    rows = [
        ranking_row(f"p{i}", block=block, planner=planner, score=0.0)
        for i in range(4)
        for block in ("uncluttered", "cluttered")
        for planner in ("a", "b")
    ]
    people = pd.DataFrame([participant_row(f"p{i}") for i in range(4)])
    result = analyse(pd.DataFrame(rows), people)
    mann_whitney = [t for t in result.h1 if t.test.startswith("Mann-Whitney")]
    paired = [t for t in result.h1 if t.test.startswith("Wilcoxon")]
    assert len(mann_whitney) == len(paired) == 2 * 3  # section 1 (a, b) x 3 outcomes
    assert all(t.note == "all scores are equal" for t in result.normality + tuple(mann_whitney))
    assert all(t.note == "every difference is zero" for t in (*paired, *result.h2))


def test_block_and_planner_names_from_parameters() -> None:
    rows = [
        ranking_row(f"p{i}", block=block, planner=planner, score=float(i + j), section=s)
        for i in range(5)
        for j, block in enumerate(("open", "dense", "extra"))
        for planner in ("a", "b", "c")
        for s in (1, 2)
    ]
    people = pd.DataFrame([participant_row(f"p{i}") for i in range(5)])
    default = analyse(pd.DataFrame(rows), people, models=False)
    assert default.blocks == analysis.DEFAULT_BLOCKS
    assert all(t.note for t in default.h1)  # the default blocks are not in the data
    assert default.h2 == () and any("two planners" in n for n in default.notes)
    named = analyse(
        pd.DataFrame(rows), people, blocks=("open", "dense"), planners=("c", "a"), models=False
    )
    assert {t.block for t in named.h1} == {"open vs dense"}
    assert {t.planner for t in named.h2} == {"c vs a"}
    scored = [
        t for t in named.h1 if t.test in ("Mann-Whitney U", "Wilcoxon signed-rank (mean score)")
    ]
    assert len(scored) == 3 * 2 * 2 and all(not math.isnan(t.statistic) for t in scored)
    assert [t.planner for t in named.h1[::12]] == ["c", "a", "b"]  # H2's order first


def test_no_rows_at_all() -> None:
    responses, people = _people_frames()
    empty = analyse(responses.iloc[0:0], people.iloc[0:0])
    assert empty.empty and empty.descriptives == () and empty.tests == ()
    assert all(not m.ok for m in empty.models)
    assert analysis_rows(empty)  # the models' notes


# --- models ------------------------------------------------------------------------------


def test_models_fit_and_are_labelled(result: analysis.AnalysisResult) -> None:
    linear, logistic = result.models
    assert linear.kind == "mixed linear" and logistic.kind == "mixed logistic"
    assert "variational Bayes" in logistic.method
    for m in (linear, logistic):
        assert m.ok, m.note
        assert m.n == 960 and m.n_participants == 16 and m.n_targets == 15
        assert len(m.terms) == 8  # planner x block x section, two levels each
        names = [t.name for t in m.terms]
        assert "C(block)[T.cluttered]" in names  # the first block is the reference
        assert "C(planner)[T.potential_field]" in names
        for t in m.terms:
            assert t.ci_low < t.estimate < t.ci_high
        assert {name for name, _ in m.random_effects} >= {"participant SD", "target SD"}
    clutter = next(t for t in linear.terms if t.name == "C(block)[T.cluttered]")
    assert clutter.estimate > 0 and clutter.p_value < 0.05


@pytest.mark.filterwarnings("ignore:The MLE may be on the boundary")
def test_linear_model_matches_statsmodels(study: tuple[pd.DataFrame, pd.DataFrame]) -> None:
    import statsmodels.formula.api as smf

    rows = analysis.select_rows(*study)
    fit = analysis.linear_model(rows, blocks=("uncluttered", "cluttered"))
    data = rows.assign(
        block=pd.Categorical(rows["block"], categories=["uncluttered", "cluttered"]), _all=1
    )
    direct = smf.mixedlm(
        "rank_distance_score ~ C(planner) * C(block) * C(section)",
        data,
        groups="_all",
        re_formula="0",
        vc_formula=analysis.VC,
    ).fit(reml=True, method=list(analysis.LINEAR_OPTIMISERS))
    assert [t.estimate for t in fit.terms] == pytest.approx(list(direct.fe_params), rel=1e-6)
    assert fit.converged and direct.converged


def test_a_failing_fit_is_a_note(
    monkeypatch: pytest.MonkeyPatch, study: tuple[pd.DataFrame, pd.DataFrame]
) -> None:
    import statsmodels.regression.mixed_linear_model as mlm

    def broken(*_args: object, **_kwargs: object) -> None:
        raise np.linalg.LinAlgError("Singular matrix")

    monkeypatch.setattr(mlm.MixedLM, "fit", broken)
    fit = analysis.linear_model(analysis.select_rows(*study))
    assert not fit.ok and "Singular matrix" in fit.note


def test_analysis_rows(result: analysis.AnalysisResult) -> None:
    rows = analysis_rows(result)
    assert all(list(r) == list(analysis.CSV_COLUMNS) for r in rows)
    tests = [r for r in rows if r["hypothesis"] in ("normality", "H1", "H2")]
    assert len(tests) == len(result.tests)
    models = [r for r in rows if r["hypothesis"] == analysis.ADDED]
    assert {r["test"] for r in models} == {"mixed linear", "mixed logistic"}
    assert len(models) == 16 and all(r["ci_low"] < r["statistic"] < r["ci_high"] for r in models)
    pd.DataFrame(rows).to_csv(index=False)  # writes as a CSV


def test_models_are_not_fitted_above_the_size_limit(monkeypatch: pytest.MonkeyPatch) -> None:
    from tests.support.analysis_data import random_study

    responses, people = random_study(seed=5)
    rows = analysis.select_rows(responses, people)
    monkeypatch.setattr(analysis, "MAX_MODEL_ROWS", len(rows) - 1)
    for fit in (analysis.linear_model(rows), analysis.logistic_model(rows)):
        assert not fit.ok and "not fitted: more than" in fit.note


@given(
    st.lists(st.integers(0, 5), min_size=1, max_size=30),
    st.lists(st.integers(0, 5), min_size=1, max_size=30),
)
def test_rank_biserial_from_ranks_equals_the_pairwise_definition(
    a: list[int], b: list[int]
) -> None:
    x, y = np.asarray(a, float), np.asarray(b, float)
    diff = x[:, None] - y[None, :]
    pairwise = (np.sum(diff > 0) - np.sum(diff < 0)) / diff.size
    assert analysis.rank_biserial_independent(x, y) == pytest.approx(pairwise)


# --- the paper's "first rank" and the within-subjects H1 -----------------------------------


def _hand_built() -> tuple[pd.DataFrame, pd.DataFrame, dict[tuple[str, str, str], list[float]]]:
    """Six participants, two targets per block x planner (section 1), first-rank distances
    written out: d[(participant, block, planner)] lists the rank-1 guess's distance per
    target (0.0: rank 1 was the target)."""
    d = {
        ("p0", "uncluttered", "pf"): [0.0, 0.0], ("p0", "uncluttered", "bo"): [0.0, 0.5],
        ("p0", "cluttered", "pf"): [0.25, 0.0], ("p0", "cluttered", "bo"): [1.0, 1.25],
        ("p1", "uncluttered", "pf"): [0.5, 0.0], ("p1", "uncluttered", "bo"): [0.0, 0.0],
        ("p1", "cluttered", "pf"): [0.0, 0.75], ("p1", "cluttered", "bo"): [1.5, 0.5],
        ("p2", "uncluttered", "pf"): [0.0, 0.0], ("p2", "uncluttered", "bo"): [0.75, 0.0],
        ("p2", "cluttered", "pf"): [0.25, 0.5], ("p2", "cluttered", "bo"): [0.5, 0.0],
        ("p3", "uncluttered", "pf"): [0.0, 0.75], ("p3", "uncluttered", "bo"): [0.0, 0.0],
        ("p3", "cluttered", "pf"): [0.0, 0.0], ("p3", "cluttered", "bo"): [1.75, 1.0],
        ("p4", "uncluttered", "pf"): [0.0, 0.0], ("p4", "uncluttered", "bo"): [0.25, 0.25],
        ("p4", "cluttered", "pf"): [0.5, 1.0], ("p4", "cluttered", "bo"): [0.75, 1.5],
        ("p5", "uncluttered", "pf"): [0.25, 0.0], ("p5", "uncluttered", "bo"): [0.0, 0.0],
        ("p5", "cluttered", "pf"): [1.25, 0.0], ("p5", "cluttered", "bo"): [0.0, 0.5],
    }  # fmt: skip
    # Values in quarters: every mean is exact, so the test sees the ties the data have.
    rows = []
    for (pid, block, planner), firsts in d.items():
        for target, first in enumerate(firsts, start=1):
            # A far first guess: the target comes third, after a second guess 0.5 away.
            rank = 1 if first == 0.0 else 2 if first < 1.0 else 3
            second = 0.0 if rank == 2 else 0.5
            rows.append(ranking_row(
                pid, block=block, planner=planner, target_id=target, target_rank=rank,
                score=first + (second if rank == 3 else 0.0),
                distances=(first, second, 0.0 if rank == 3 else 1.0, 1.5, 2.0),
            ))  # fmt: skip
    people = pd.DataFrame([participant_row(f"p{i}") for i in range(6)])
    return pd.DataFrame(rows), people, d


def _one(tests: tuple[analysis.TestResult, ...], **where: str) -> analysis.TestResult:
    (found,) = [t for t in tests if all(getattr(t, k) == v for k, v in where.items())]
    return found


def test_the_first_rank_tests_are_scipys_on_hand_built_data() -> None:
    responses, people, d = _hand_built()
    result = analyse(responses, people, blocks=("uncluttered", "cluttered"),
                     planners=("pf", "bo"), models=False)  # fmt: skip
    people_ids = [f"p{i}" for i in range(6)]
    # H1 as the paper ran it: every ranking's first-rank distance, uncluttered vs cluttered.
    for planner in ("pf", "bo"):
        a = [v for p in people_ids for v in d[(p, "uncluttered", planner)]]
        b = [v for p in people_ids for v in d[(p, "cluttered", planner)]]
        expected = stats.mannwhitneyu(a, b, alternative="two-sided")
        t = _one(result.h1, planner=planner, test="Mann-Whitney U (first rank)")
        assert (t.statistic, t.p_value) == pytest.approx((expected.statistic, expected.pvalue))
        assert t.n == 24 and t.origin.startswith(analysis.PAPER_READING)
    # H2, as the paper reports it ("Wilcoxon signed-rank test for the first rank"): each
    # participant's mean first-rank distance with the first-listed planner vs the second.
    for block in ("uncluttered", "cluttered"):
        a = [sum(d[(p, block, "pf")]) / 2 for p in people_ids]
        b = [sum(d[(p, block, "bo")]) / 2 for p in people_ids]
        expected = stats.wilcoxon(a, b)
        t = _one(result.h2, block=block, test="Wilcoxon signed-rank (first rank)")
        assert (t.statistic, t.p_value) == pytest.approx((expected.statistic, expected.pvalue))
        assert t.planner == "pf vs bo" and t.n == 6
        assert t.effect_size == pytest.approx(analysis.rank_biserial_paired(np.subtract(a, b)))
        assert t.origin == analysis.PAPER_READING
    # The three readings disagree on these data, which is why each is a row of its own.
    cluttered = {t.test: t.p_value for t in result.h2 if t.block == "cluttered"}
    assert len(set(cluttered.values())) == 3


def test_the_within_subjects_h1_is_scipys_wilcoxon_on_participant_means() -> None:
    responses, people, d = _hand_built()
    result = analyse(responses, people, blocks=("uncluttered", "cluttered"),
                     planners=("pf", "bo"), models=False)  # fmt: skip
    for planner in ("pf", "bo"):
        for test, column in WILCOXON.items():
            uncluttered, cluttered = [], []
            for p in (f"p{i}" for i in range(6)):
                means = []
                for block in ("uncluttered", "cluttered"):
                    mine = responses[(responses["participant_id"] == p)
                                     & (responses["block"] == block)
                                     & (responses["planner"] == planner)]  # fmt: skip
                    values = [float(v) for v in mine[column]]
                    means.append(sum(values) / len(values))
                uncluttered.append(means[0])
                cluttered.append(means[1])
            t = _one(result.h1, planner=planner, test=test)
            assert t.added and t.origin == analysis.ADDED_PAIRED
            assert t.n == 6
            if np.allclose(uncluttered, cluttered):
                assert t.note == "every difference is zero"
                continue
            expected = stats.wilcoxon(uncluttered, cluttered)
            assert (t.statistic, t.p_value) == pytest.approx(
                (expected.statistic, expected.pvalue)
            ), (planner, test)
            assert t.effect_size == pytest.approx(
                analysis.rank_biserial_paired(np.subtract(uncluttered, cluttered))
            )
    # Paired and independent tests are one Holm family.
    holm = multipletests([t.p_value for t in result.h1], method="holm")[1]
    assert [t.p_holm for t in result.h1] == pytest.approx(list(holm))


def test_the_planner_order_is_the_given_one_and_flips_label_and_sign(
    study: tuple[pd.DataFrame, pd.DataFrame],
) -> None:
    forward = analyse(*study, planners=("potential_field", "bodden"), models=False)
    backward = analyse(*study, planners=("bodden", "potential_field"), models=False)
    assert {t.planner for t in forward.h2} == {"potential_field vs bodden"}
    assert {t.planner for t in backward.h2} == {"bodden vs potential_field"}
    assert len(forward.h2) == len(backward.h2) == 12
    for f, b in zip(forward.h2, backward.h2, strict=True):
        assert (f.block, f.section, f.test) == (b.block, b.section, b.test)
        assert f.p_value == pytest.approx(b.p_value) and f.statistic == pytest.approx(b.statistic)
        assert f.effect_size == pytest.approx(-b.effect_size)
    # The same order everywhere: descriptives and H1 list the first-listed planner first.
    assert [c.planner for c in forward.descriptives[:2]] == ["potential_field"] * 2
    assert forward.h1[0].planner == "potential_field" and backward.h1[0].planner == "bodden"
    # Bodden's planner scores worse in clutter in these data: the sign says which way.
    score = _one(forward.h2, block="cluttered", section="1",
                 test="Wilcoxon signed-rank (mean score)")  # fmt: skip
    assert score.effect_size < 0  # potential field (first-listed) lower, i.e. better


def test_analysis_rows_say_where_each_test_comes_from(result: analysis.AnalysisResult) -> None:
    rows = analysis_rows(result)
    origins = {(r["hypothesis"], r["test"]): r["origin"] for r in rows}
    assert origins[("H1", "Mann-Whitney U (first rank)")] == (
        "the paper's test and reading (first rank); treats rankings as independent, as the "
        "paper did"
    )
    assert origins[("H1", "Wilcoxon signed-rank (mean score)")].startswith(analysis.ADDED)
    assert origins[("H2", "Wilcoxon signed-rank (first rank)")] == analysis.PAPER_READING
    assert origins[("H2", "Wilcoxon signed-rank (mean score)")] == analysis.PAPER
    assert origins[(analysis.ADDED, "mixed linear")] == analysis.ADDED
