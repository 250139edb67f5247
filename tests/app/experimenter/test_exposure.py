"""Exposure at the pauses: the table is the planners' own cuts, the warning names unequal cuts
(the default study) and not equal ones (studies/equal-exposure.toml), the pages, the served
process's log, the report and the mixed models' covariate."""

from __future__ import annotations

import logging
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from fastapi.testclient import TestClient

from app.core.config import Settings
from app.experimenter import analysis
from app.experimenter.exposure import (
    EXPOSURE_TOLERANCE,
    Spread,
    exposure_gaps,
    exposure_warnings,
    motion_cuts,
    study_exposure,
)
from app.experimenter.report import render_report
from app.main import create_app
from app.study.definition import DEFAULT_DEFINITION_PATH
from app.study.runtime import StudyRuntime
from tests.support.admin_session import sign_in
from tests.support.analysis_data import random_study
from tests.support.paths import REPO_ROOT

REPO = REPO_ROOT
EQUAL_EXPOSURE = REPO / "studies" / "equal-exposure.toml"


@pytest.fixture
def cache(cache_dir: Path, runtime: StudyRuntime) -> Path:
    """The test's cache, with the default study's planned motions."""
    return cache_dir


@pytest.fixture(scope="module")
def default_runtime(runtime: StudyRuntime) -> StudyRuntime:
    return runtime


@pytest.fixture(scope="module")
def equal_runtime(study_runtimes: Callable[[Path], StudyRuntime]) -> StudyRuntime:
    return study_runtimes(EQUAL_EXPOSURE)


# -- the table ---------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["default", "equal"])
def test_the_table_is_the_planners_own_cut_fractions(
    which: str, default_runtime: StudyRuntime, equal_runtime: StudyRuntime
) -> None:
    runtime = default_runtime if which == "default" else equal_runtime
    definition = runtime.definition
    table = study_exposure(runtime)
    assert [(r.block, r.planner) for r in table] == [
        (b.name, p) for b in definition.blocks for p in definition.planners
    ]
    for row in table:
        block = next(b for b in definition.blocks if b.name == row.block)
        layout = runtime.layouts[row.block]
        trajectories = [runtime.motion(row.block, t, row.planner).trajectory for t in block.targets]
        assert row.n_motions == len(block.targets)
        assert [c.cut for c in row.cuts] == list(range(1, definition.n_sections))
        for cut in row.cuts:
            # The trajectory's own boundary fractions: (time, path) of every section boundary.
            time = [tr.boundary_fractions()[cut.cut][0] for tr in trajectories]
            path = [tr.boundary_fractions()[cut.cut][1] for tr in trajectories]
            ends = [tr.p_base_gripper[tr.section_slice(cut.cut)[1]] for tr in trajectories]
            goals = [layout.by_id(t).position for t in block.targets]
            distance = [np.hypot(*(e[:2] - g[:2])) for e, g in zip(ends, goals, strict=True)]
            for spread, values in (
                (cut.time_fraction, time),
                (cut.path_fraction, path),
                (cut.distance_m, distance),
            ):
                assert spread.mean == pytest.approx(np.mean(values), abs=1e-12)
                assert (spread.low, spread.high) == pytest.approx(
                    (min(values), max(values)), abs=1e-12
                )
            assert cut.ranked == (cut.cut in definition.rank_after_sections)
    # Time fractions are what the samples say: the cut sample's time over the motion's.
    trajectory = runtime.motion(*next(iter(runtime.motions))).trajectory
    for cut, motion_cut in zip(
        trajectory.cuts, motion_cuts(trajectory, [0, 0, 0], (1,)), strict=True
    ):
        assert motion_cut.time_fraction == pytest.approx(
            trajectory.t[cut.index] / trajectory.duration, abs=1e-12
        )


def test_the_default_studys_cuts_are_unequal_and_equal_exposures_are_not(
    default_runtime: StudyRuntime, equal_runtime: StudyRuntime
) -> None:
    gaps = exposure_gaps(study_exposure(default_runtime))
    assert {(g.block, g.cut) for g in gaps} == {
        (b, c) for b in ("uncluttered", "cluttered") for c in (1, 2)
    }
    for gap in gaps:  # Bodden's motions pause later under the published cut rule
        assert gap.late == "bodden" and gap.early == "potential_field"
        assert gap.difference > EXPOSURE_TOLERANCE
    words = exposure_warnings(default_runtime)
    assert len(words) == 4 and all("more than 5% apart" in w for w in words)
    assert (
        "cluttered, pause after section 1: bodden's motions pause at 56% of their time"
        in "".join(words)
    )
    assert exposure_warnings(equal_runtime) == []
    for row in study_exposure(equal_runtime):  # every motion pauses at the same shares
        for cut in row.cuts:
            assert cut.time_fraction.high - cut.time_fraction.low < 1e-9
            assert cut.path_fraction.mean == pytest.approx(cut.time_fraction.mean, abs=1e-9)


def test_the_tolerance_decides(default_runtime: StudyRuntime) -> None:
    table = study_exposure(default_runtime)
    largest = max(g.difference for g in exposure_gaps(table))
    assert exposure_gaps(table, tolerance=largest) == ()
    assert len(exposure_gaps(table, tolerance=largest - 1e-6)) == 1


def test_unranked_pauses_do_not_warn(default_runtime: StudyRuntime) -> None:
    table = study_exposure(default_runtime)
    unranked = tuple(
        type(row)(row.block, row.planner, row.n_motions,
                  tuple(type(c)(c.cut, c.cut == 1, c.time_fraction, c.path_fraction, c.distance_m)
                        for c in row.cuts))
        for row in table
    )  # fmt: skip
    assert {g.cut for g in exposure_gaps(unranked)} == {1}


# -- the pages, the served process, the report ------------------------------------------------


def _settings(settings: Settings, cache: Path, definition: Path) -> Settings:
    return settings.model_copy(update={"definition": definition, "cache_dir": cache})


def _cells(html: str) -> list[list[str]]:
    """The exposure table's rows, as the text of their cells."""
    table = html.split('<table class="exposure">', 1)[1].split("</table>", 1)[0]
    rows = re.findall(r"<tr>(.*?)</tr>", table.split("<tbody>", 1)[1], re.DOTALL)
    return [
        [" ".join(re.sub(r"<[^>]+>", " ", cell).split())
         for cell in re.findall(r"<td[^>]*>(.*?)</td>", r, re.DOTALL)]
        for r in rows
    ]  # fmt: skip


def test_the_study_page_shows_the_table_and_warns(
    settings: Settings, cache: Path, default_runtime: StudyRuntime, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.WARNING, logger="app.services"):
        with TestClient(create_app(_settings(settings, cache, DEFAULT_DEFINITION_PATH))) as client:
            sign_in(client)
            page = client.get("/admin/study").text
    assert "Unequal exposure" in page and 'class="problem exposure-warning"' in page
    rows = _cells(page)
    table = study_exposure(default_runtime)
    assert len(rows) == sum(len(r.cuts) for r in table)
    row = table[-1]  # cluttered, bodden
    cut = row.cuts[1]
    assert rows[-1] == [
        "cluttered", "bodden", "2",
        f"{100 * cut.time_fraction.mean:.0f} % ({100 * cut.time_fraction.low:.0f}–"
        f"{100 * cut.time_fraction.high:.0f})",
        f"{100 * cut.path_fraction.mean:.0f} % ({100 * cut.path_fraction.low:.0f}–"
        f"{100 * cut.path_fraction.high:.0f})",
        f"{100 * cut.distance_m.mean:.1f} ({100 * cut.distance_m.low:.1f}–"
        f"{100 * cut.distance_m.high:.1f})",
    ]  # fmt: skip
    assert rows[-1][5] == "3.5 (2.2–4.5)"  # the figure: 2.2-4.5 cm at the second pause
    # xi with its unit: the published formula's in m², the others without one.
    assert "xi (paper)<div" in page and "m²" in page and "xi (scale_free)" in page
    logged = [r.getMessage() for r in caplog.records if r.name == "app.services"]
    assert sum("unequal exposure" in m for m in logged) == 4


def test_equal_exposure_has_the_table_and_no_warning(
    settings: Settings, cache: Path, equal_runtime: StudyRuntime, caplog: pytest.LogCaptureFixture
) -> None:
    with caplog.at_level(logging.WARNING, logger="app.services"):
        with TestClient(create_app(_settings(settings, cache, EQUAL_EXPOSURE))) as client:
            sign_in(client)
            page = client.get("/admin/study").text
    assert "Unequal exposure" not in page
    assert all(row[3].startswith("21 % (21–21)") for row in _cells(page) if row[2] == "1")
    assert not [r for r in caplog.records if "unequal exposure" in r.getMessage()]


def test_the_preview_page_shows_the_chosen_motions_pauses(
    settings: Settings, cache: Path, default_runtime: StudyRuntime
) -> None:
    with TestClient(create_app(_settings(settings, cache, DEFAULT_DEFINITION_PATH))) as client:
        sign_in(client)
        page = client.get("/admin/preview?block=cluttered&target=12&planner=bodden").text
    trajectory = default_runtime.motion("cluttered", 12, "bodden").trajectory
    target = default_runtime.layouts["cluttered"].by_id(12).position
    expected = [
        [str(k), f"{100 * t:.0f} %", f"{100 * p:.0f} %",
         f"{100 * np.hypot(*(trajectory.p_base_gripper[c.index, :2] - target[:2])):.1f}"]
        for k, ((t, p), c) in enumerate(
            zip(trajectory.boundary_fractions()[1:-1], trajectory.cuts, strict=True), start=1
        )
    ]  # fmt: skip
    assert "Exposure at the pauses" in page and _cells(page) == expected


def test_the_report_has_the_exposure_table(default_runtime: StudyRuntime) -> None:
    responses, people = random_study(seed=3, n_participants=4)
    result = analysis.analyse(responses, people, models=False)
    table = study_exposure(default_runtime)
    page = render_report(result, title="t", exposure=table)
    assert "Exposure at the pauses" in page and "Unequal exposure" in page
    assert len(_cells(page)) == sum(len(r.cuts) for r in table)
    assert "Exposure at the pauses" not in render_report(result, title="t")


# -- the mixed models' covariate --------------------------------------------------------------


@pytest.mark.filterwarnings("ignore::Warning")
def test_the_cut_fraction_is_a_covariate_of_the_mixed_models_where_it_varies() -> None:
    import statsmodels.formula.api as smf

    responses, people = random_study(seed=11, n_participants=12)
    rng = np.random.default_rng(0)
    # Per motion (target x planner) its own pause, as under the published cut rule.
    keys = list(zip(responses["block"], responses["target_id"], responses["planner"], strict=True))
    shift = {key: rng.uniform(-0.1, 0.1) for key in sorted(set(keys))}
    varied = responses.assign(
        section_end_time_fraction=responses["section"] / 3 + [shift[k] for k in keys]
    )
    rows = analysis.select_rows(varied, people)
    linear, logistic = (
        analysis.linear_model(rows, blocks=("uncluttered", "cluttered")),
        analysis.logistic_model(rows, blocks=("uncluttered", "cluttered")),
    )
    for fit in (linear, logistic):
        assert fit.ok, fit.note
        assert fit.formula.endswith("C(planner) * C(block) * C(section) + cut_fraction")
        assert "cut_fraction" in [t.name for t in fit.terms] and len(fit.terms) == 9
        assert "cut_fraction: covariate (exposure)" in fit.note
    direct = smf.mixedlm(
        "rank_distance_score ~ C(planner) * C(block) * C(section) + cut_fraction",
        rows.assign(
            block=pd.Categorical(rows["block"], categories=["uncluttered", "cluttered"]),
            cut_fraction=rows["section_end_time_fraction"].astype(float),
            _all=1,
        ),
        groups="_all",
        re_formula="0",
        vc_formula=analysis.VC,
    ).fit(reml=True, method=list(analysis.LINEAR_OPTIMISERS))
    assert [t.estimate for t in linear.terms] == pytest.approx(list(direct.fe_params), rel=1e-6)
    # The same fraction for every ranking of a cell (equal exposure) adds nothing: left out.
    equal = analysis.linear_model(analysis.select_rows(responses, people))
    assert "cut_fraction" not in equal.formula and "(equal exposure)" in equal.note
    assert len(equal.terms) == 8


# -- the Pilot page: the power of two study files side by side --------------------------------


def test_the_pilot_page_compares_two_study_files(
    settings: Settings, cache: Path, default_runtime: StudyRuntime
) -> None:
    from app import crud
    from app.core.db import Database
    from app.simulate.power import power_curves
    from tests.support.admin_session import csrf_token

    served = power_curves(default_runtime, ns=(4, 8), runs=3, seed=2)
    assert served.extra["study_file"] == str(DEFAULT_DEFINITION_PATH)
    db = Database(settings.database_url)
    try:
        with db.write() as session:
            served_id = crud.add_power_run(session, result=served.to_dict())
    finally:
        db.dispose()
    with TestClient(create_app(_settings(settings, cache, DEFAULT_DEFINITION_PATH))) as client:
        sign_in(client)
        page = client.get("/admin/pilot").text
        # The served study, then the project's example studies.
        offered = re.findall(r'<option value="([^"]*)"[^>]*>([^<]*)</option>', page)
        studies = [(value, label) for value, label in offered if "toml" in label]
        assert studies[0] == ("", "app/study/default.toml (served)")
        assert ("studies/equal-exposure.toml", "studies/equal-exposure.toml") in studies
        form = {"csrf_token": csrf_token(client, "/admin/pilot"), "sizes": "4 8", "runs": "3",
                "seed": "2", "observer": "goal_inference"}  # fmt: skip
        for bad in ("studies/nothing.toml", "../app/study/default.toml", "/etc/passwd"):
            refused = client.post("/admin/pilot/power", data={**form, "study": bad})
            assert refused.status_code == 422 and "unknown study file" in refused.text, bad
        started = client.post(
            "/admin/pilot/power",
            data={**form, "study": "studies/equal-exposure.toml"},
            follow_redirects=False,
        )
        assert started.status_code == 303
        assert client.app.state.services.power_jobs.wait(240) == 0  # type: ignore[attr-defined]
        shown = client.get("/admin/pilot").text  # the newest: the equal-exposure study's
        assert "Study file: <code>studies/equal-exposure.toml</code>" in shown
        assert "STUDY_DEFINITION=studies/equal-exposure.toml python -m app power" in shown
        assert '<option value="studies/equal-exposure.toml" selected>' in shown
        equal_id = served_id + 1
        assert f"/admin/pilot?run={equal_id}&amp;compare={served_id}" in shown
        side = client.get(f"/admin/pilot?run={equal_id}&compare={served_id}")
        assert side.status_code == 200
        assert f"Side by side: simulation {equal_id} and simulation {served_id}" in side.text
        table = side.text.split('class="analysis power-comparison"', 1)[1].split("</table>")[0]
        cells = re.findall(r"<td[^>]*>(.*?)</td>", table, re.DOTALL)
        # The served study's cluttered section-1 score test, its power at n = 4 and 8.
        i = next(
            k for k, t in enumerate(served.tests)
            if (t.hypothesis, t.block, t.section) == ("H2", "cluttered", "1") and "score" in t.test
        )  # fmt: skip
        rows = [cells[k : k + 8] for k in range(0, len(cells), 8)]
        row = next(r for r in rows if r[:4] == ["H2", "cluttered", served.tests[i].planner, "1"]
                   and r[4] == served.tests[i].test)  # fmt: skip
        assert [c.split(" · ")[1] for c in row[5:7]] == [f"{v:.2f}" for v in served.power[i]]
        assert client.get(f"/admin/pilot?run={equal_id}&compare=99").status_code == 404
        same = client.get(f"/admin/pilot?run={equal_id}&compare={equal_id}")
        assert same.status_code == 422 and "two different" in same.text


def test_the_readme_quotes_the_exposure_of_both_study_files(
    default_runtime: StudyRuntime, equal_runtime: StudyRuntime
) -> None:
    readme = (REPO / "docs" / "analysis.md").read_text()
    section = readme.split("## Before you run: exposure", 1)[1].split("\n## ", 1)[0]
    words = {"potential_field": "potential field", "bodden": "Bodden"}

    def share(spread: Spread) -> str:
        if round(100 * spread.low) == round(100 * spread.high):
            return f"{100 * spread.mean:.0f} %"
        return f"{100 * spread.mean:.0f} % ({100 * spread.low:.0f}–{100 * spread.high:.0f})"

    def cm(spread: Spread) -> str:
        return f"{100 * spread.mean:.1f} cm ({100 * spread.low:.1f}–{100 * spread.high:.1f})"

    for runtime in (default_runtime, equal_runtime):
        for row in study_exposure(runtime):
            cells = " | ".join(f"{share(c.time_fraction)} | {cm(c.distance_m)}" for c in row.cuts)
            assert f"| {words[row.planner]} | {cells} |" in section, (row.block, row.planner)
