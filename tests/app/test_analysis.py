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
from tests.app.analysis_data import participant_row, random_study, ranking_row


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


def test_h1_is_mann_whitney_with_holm(
    study: tuple[pd.DataFrame, pd.DataFrame], result: analysis.AnalysisResult
) -> None:
    responses, _ = study
    assert result.blocks == ("uncluttered", "cluttered")
    assert len(result.h1) == 4
    for t in result.h1:
        a = _cell(responses, "uncluttered", t.planner, int(t.section))["rank_distance_score"]
        b = _cell(responses, "cluttered", t.planner, int(t.section))["rank_distance_score"]
        expected = stats.mannwhitneyu(a, b, alternative="two-sided")
        assert t.block == "uncluttered vs cluttered" and t.test == "Mann-Whitney U"
        assert (t.statistic, t.p_value) == pytest.approx((expected.statistic, expected.pvalue))
        assert t.effect_size == pytest.approx(2 * expected.statistic / (len(a) * len(b)) - 1)
        assert t.n == len(a) + len(b)
    holm = multipletests([t.p_value for t in result.h1], method="holm")[1]
    assert [t.p_holm for t in result.h1] == pytest.approx(list(holm))
    assert all(t.effect_size < 0 for t in result.h1)  # the cluttered block scores worse


def test_h2_is_wilcoxon_on_participant_means_with_holm(
    study: tuple[pd.DataFrame, pd.DataFrame], result: analysis.AnalysisResult
) -> None:
    responses, _ = study
    assert result.planners == ("bodden", "potential_field")
    assert len(result.h2) == 2 * 2 * 2  # block x section x (score, top-1)
    for t in result.h2:
        assert t.planner == "bodden vs potential_field"
        column = "rank_distance_score" if "mean score" in t.test else "correct"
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
    assert all(t.note == "all scores are equal" for t in result.normality + result.h1)
    assert all(t.note == "every difference is zero" for t in result.h2)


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
    assert all(not math.isnan(t.statistic) for t in named.h1)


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


def test_a_failing_fit_is_a_note(monkeypatch: pytest.MonkeyPatch, study) -> None:  # type: ignore[no-untyped-def]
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
    from tests.app.analysis_data import random_study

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
