"""Power simulations: simulated rankings scored as the export scores them, tested as the
analysis tests them, the power of a known effect and of no effect, the command and the page."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from hypothesis import given, settings
from hypothesis import strategies as st

from app.core.config import Settings
from app.core.db import Database
from app.experimenter import analysis
from app.experimenter.power import result as power_result
from app.experimenter.power.result import PowerResult
from app.experimenter.power.text import effect_sign, format_power
from app.experimenter.scores import score_with_table
from app.main import create_app
from app.models import PowerRun
from app.simulate import batched_tests, power, power_study
from app.study.definition import DEFAULT_DEFINITION_PATH
from app.study.runtime import StudyRuntime
from planners import ObserverParams
from planners.observers import simulate_rankings
from tests.support.admin_session import csrf_token, sign_in
from tests.support.paths import REPO_ROOT

ROOT = REPO_ROOT


@pytest.fixture
def cache(cache_dir: Path, runtime: StudyRuntime) -> Path:
    """The test's cache, with the default study's planned motions."""
    return cache_dir


@pytest.fixture(scope="module")
def motions(runtime: StudyRuntime) -> power_study.StudyMotions:
    return power_study.analysed_motions(runtime)


def _same_tests(got: list[Any], expected: list[Any]) -> None:
    """The batched tests equal scipy's one call per row (a note where scipy has no p)."""
    assert len(got) == len(expected)
    for mine, theirs in zip(got, expected, strict=True):
        if math.isnan(theirs.p_value):
            assert math.isnan(mine.p_value) and mine.note == theirs.note
        else:
            assert mine.p_value == pytest.approx(theirs.p_value, rel=1e-9)
            assert mine.statistic == pytest.approx(theirs.statistic)
            assert mine.effect_size == pytest.approx(theirs.effect_size)
            assert mine.n == theirs.n


def test_the_simulated_motions_are_the_studys_analysed_ones(
    runtime: StudyRuntime, motions: power_study.StudyMotions
) -> None:
    definition = runtime.definition
    expected = {
        (b.name, t, p) for b in definition.blocks for t in b.targets for p in definition.planners
    }
    assert set(motions.keys) == expected and len(motions.keys) == 30  # no practice
    assert motions.sections == (1, 2)
    for key, seen in zip(motions.keys, motions.seen, strict=True):
        trajectory = runtime.motion(*key).trajectory
        # What is seen before the ranking after section s: the path up to the s-th cut.
        for path, cut in zip(seen.paths, trajectory.cuts, strict=True):
            np.testing.assert_array_equal(path[-1], trajectory.p_base_gripper[cut.index])


def test_scores_are_the_exports_scores(
    runtime: StudyRuntime, motions: power_study.StudyMotions
) -> None:
    rankings = simulate_rankings(motions.seen, ObserverParams(), 8, np.random.default_rng(3))
    scores, correct = power_study.score_rankings(rankings, motions)
    first = power_study.first_rank_distances(rankings, motions)
    for m, key in enumerate(motions.keys):
        layout = runtime.layouts[key[0]]
        table = {i: float(d) for i, d in zip(layout.ids, motions.distances[m], strict=True)}
        for p in range(8):
            for s in range(2):
                ids = [layout.ids[g] for g in rankings[p, m, s]]
                expected = score_with_table(ids, key[1], table)
                assert scores[p, m, s] == pytest.approx(expected.score, abs=1e-12)
                assert correct[p, m, s] == expected.correct
                # The first rank: balanced_distance_1, the rank-1 guess's distance.
                assert first[p, m, s] == pytest.approx(table[ids[0]], abs=1e-12)


@pytest.mark.slow
@settings(max_examples=80, deadline=None)
@given(
    n=st.one_of(st.integers(1, 20), st.integers(45, 60)),  # permutation, exact, normal
    rows=st.integers(1, 6),
    seed=st.integers(0, 10_000),
    values=st.sampled_from([(0.0, 0.2, 0.4, 1.0), (0.0, 1.0), (0.1, 0.35, 0.9, 2.5, 3.0)]),
)
def test_wilcoxon_rows_are_the_analysis_wilcoxon(n, rows, seed, values) -> None:
    # Few distinct values: ties and zero differences, as participant means of top-1 shares.
    rng = np.random.default_rng(seed)
    a = rng.choice(values, size=(rows, n))
    b = rng.choice(values, size=(rows, n))
    if seed % 3 == 0:
        b = b + rng.normal(0, 1e-3, size=b.shape)  # no ties: scipy's exact branch
    where = analysis.Where("H2", "block", "p vs q", "1")
    got = batched_tests.wilcoxon_rows(a, b, where, "Wilcoxon signed-rank (test)")
    expected = [
        analysis.wilcoxon(a[r], b[r], where, "Wilcoxon signed-rank (test)") for r in range(rows)
    ]
    _same_tests(got, expected)


@settings(max_examples=40, deadline=None)
@given(
    sizes=st.sampled_from([(2, 3), (5, 7), (9, 9), (10, 20), (40, 80)]),
    rows=st.integers(1, 5),
    seed=st.integers(0, 10_000),
    values=st.sampled_from([(0.0, 1.0), (0.0, 0.2, 0.4, 1.0), None]),
)
def test_mann_whitney_rows_are_the_analysis_mann_whitney(sizes, rows, seed, values) -> None:
    # 0/1 values (top-1 correctness), few distinct values (ties), continuous; small groups are
    # tested one by one, larger ones in one call.
    rng = np.random.default_rng(seed)
    shape_a, shape_b = (rows, sizes[0]), (rows, sizes[1])
    if values is None:
        a, b = rng.normal(size=shape_a), rng.normal(0.3, 1, size=shape_b)
    else:
        a, b = rng.choice(values, size=shape_a), rng.choice(values, size=shape_b)
    if seed % 4 == 0:
        a[0], b[0] = 1.0, 1.0  # a row without variation: a note
    where = analysis.Where("H1", "u vs c", "p", "1")
    got = batched_tests.mann_whitney_rows(a, b, where, "Mann-Whitney U (test)")
    expected = [
        analysis.mann_whitney(a[r], b[r], where, "Mann-Whitney U (test)") for r in range(rows)
    ]
    _same_tests(got, expected)


@pytest.mark.slow
@pytest.mark.parametrize("n", [4, 12, 30, 60])
def test_batch_tests_are_the_analysis_tests_of_the_rows(
    motions: power_study.StudyMotions, n: int
) -> None:
    runs = 2
    rankings = simulate_rankings(motions.seen, ObserverParams(), runs * n, np.random.default_rng(n))
    scores, correct = power_study.score_rankings(rankings, motions)
    first = power_study.first_rank_distances(rankings, motions)
    shape = (runs, n, *scores.shape[1:])
    batched = batched_tests.batch_tests(
        scores.reshape(shape), correct.reshape(shape), motions, first=first.reshape(shape)
    )
    for r in range(runs):
        people = slice(r * n, (r + 1) * n)
        rows = power_study.response_frame(scores[people], correct[people], motions,
                                    first=first[people])  # fmt: skip
        reference = {
            (t.hypothesis, t.block, t.planner, t.section, t.test): t
            for t in batched_tests.study_tests(rows, motions)
        }
        got = {(t.hypothesis, t.block, t.planner, t.section, t.test): t for t in batched[r]}
        assert got.keys() == reference.keys()
        assert {k[0] for k in got} == {"normality", "H1", "H2"}
        tests = {k[4] for k in got}
        assert {"Mann-Whitney U (first rank)", "Wilcoxon signed-rank (first rank)"} <= tests
        # The study's planner order: H2 is the first-listed planner vs the second-listed.
        assert {k[2] for k in got if k[0] == "H2"} == {"potential_field vs bodden"}
        for key, expected in reference.items():
            for field in ("p_value", "p_holm", "statistic", "effect_size"):
                value, want = getattr(got[key], field), getattr(expected, field)
                assert (math.isnan(value) and math.isnan(want)) or value == pytest.approx(
                    want, rel=1e-9, abs=1e-12
                ), (key, field)


def _power(result: PowerResult, hypothesis: str) -> np.ndarray:
    return result.power[[i for i, t in enumerate(result.tests) if t.hypothesis == hypothesis]]


def test_a_large_effect_is_found_almost_always(runtime: StudyRuntime) -> None:
    # Clutter: 5 objects against 20 is a large effect on the score; n = 20 finds it.
    result = power.power_curves(runtime, ns=(4, 20), runs=40, seed=5)
    scores = ("Mann-Whitney U", "Wilcoxon signed-rank (mean score)")  # either design
    h1 = result.power[[i for i, t in enumerate(result.tests)
                       if t.hypothesis == "H1" and t.test in scores]]  # fmt: skip
    assert len(h1) == 2 * 2 * 2  # planner x section x design
    assert np.all(h1[:, 1] >= 0.95)
    assert np.all(h1[:, 1] >= h1[:, 0])  # more people, more power
    assert result.simulated == 40 * 24


def test_without_an_effect_a_test_rejects_about_alpha_of_the_time(runtime: StudyRuntime) -> None:
    # Observers who guess at random see no difference between the planners: H2's rejections
    # are type I errors, at about ALPHA.
    result = power.power_curves(runtime, ns=(15,), runs=120, seed=2, observer="random")
    h2 = _power(result, "H2")[:, 0]
    assert h2.mean() <= 0.09 and h2.max() <= 0.14, h2


def test_power_is_reproducible_and_round_trips(runtime: StudyRuntime) -> None:
    first = power.power_curves(runtime, ns=(6,), runs=10, seed=9)
    again = power.power_curves(runtime, ns=(6,), runs=10, seed=9)
    other = power.power_curves(runtime, ns=(6,), runs=10, seed=10)
    np.testing.assert_array_equal(first.power, again.power)
    assert not np.array_equal(first.effect, other.effect)
    back = PowerResult.from_dict(json.loads(json.dumps(first.to_dict())))
    np.testing.assert_array_equal(back.power, first.power)
    np.testing.assert_array_equal(np.isnan(back.power_holm), np.isnan(first.power_holm))
    assert back.tests == first.tests and back.params == first.params
    # Normality tests are not corrected: no Holm power for them.
    normality = [i for i, t in enumerate(first.tests) if t.hypothesis == "normality"]
    assert np.all(np.isnan(first.power_holm[normality]))
    assert "H2 cluttered" in format_power(first)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"ns": ()}, "at least one sample size"),
        ({"ns": (1,)}, "must lie in 2.."),
        ({"ns": (10, 10)}, "must differ"),
        ({"ns": (10.5,)}, "must be an integer"),
        ({"runs": 0}, "runs must lie in 1.."),
        ({"runs": 2.0}, "runs must be an integer"),
        ({"seed": -1}, "seed must be an integer >= 0"),
        ({"observer": "oracle"}, "unknown observer 'oracle'; the observers are: goal_inference"),
    ],
)
def test_bad_power_requests_are_refused(runtime: StudyRuntime, kwargs, message) -> None:
    with pytest.raises(ValueError, match=message):
        power.power_curves(runtime, **kwargs)


def _env(database_url: str, cache: Path) -> dict[str, str]:
    return {
        **os.environ,
        "STUDY_DATABASE_URL": database_url,
        "STUDY_DEFINITION": str(DEFAULT_DEFINITION_PATH),
        "STUDY_CACHE_DIR": str(cache),
    }


def _command(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "app", "power", *args], env=env, cwd=ROOT, capture_output=True,
        text=True, timeout=300,
    )  # fmt: skip


@pytest.mark.slow
def test_the_power_command(database_url: str, cache: Path, tmp_path: Path) -> None:
    env = _env(database_url, cache)
    done = _command("--n", "5", "10", "--runs", "6", "--seed", "3", "--out", str(tmp_path / "o"),
                    env=env)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "H1 uncluttered vs cluttered" in done.stdout and "Stored as power run" in done.stdout
    assert {p.name for p in (tmp_path / "o").iterdir()} == {"power.csv", "power.json", "power.png"}
    stored = json.loads((tmp_path / "o" / "power.json").read_text())
    assert stored["ns"] == [5, 10] and stored["runs"] == 6 and stored["seed"] == 3
    db = Database(database_url)
    try:
        with db.read() as session:
            (row,) = session.query(PowerRun).all()
            assert row.result["power"] == stored["power"] and row.observer == "goal_inference"
    finally:
        db.dispose()


def _in_process(
    *args: str,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    env: dict[str, str],
) -> tuple[int, str]:
    """`python -m app power ARGS` in this process (the command's own entry point): its exit
    status and standard error. The refusals need no process of their own."""
    from app.__main__ import main

    for name in ("STUDY_DATABASE_URL", "STUDY_DEFINITION", "STUDY_CACHE_DIR"):
        monkeypatch.setenv(name, env[name])
    capsys.readouterr()
    try:
        status = main(["power", *args])
    except SystemExit as exc:
        status = exc.code if isinstance(exc.code, int) else 1
    return status, capsys.readouterr().err


def test_the_power_command_refuses_bad_arguments(
    database_url: str,
    cache: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    env = _env(database_url, cache)
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "power.csv").write_text("taken")
    for args, message in (
        (("--n", "1"), "every sample size must lie in 2.."),
        (("--runs", "0"), "runs must lie in 1.."),
        (("--observer", "oracle"), "invalid choice: 'oracle'"),
        (("--out", str(tmp_path / "o")), "is not empty"),
    ):
        status, err = _in_process(*args, monkeypatch=monkeypatch, capsys=capsys, env=env)
        assert status == 2 and message in err, (args, err)
    unmigrated = _env(f"sqlite:///{tmp_path / 'new.db'}", cache)
    status, err = _in_process("--runs", "1", monkeypatch=monkeypatch, capsys=capsys, env=unmigrated)
    assert status == 2 and "not migrated" in err


@pytest.mark.slow
def test_the_pilot_page_runs_stores_and_shows_a_simulation(settings: Settings, cache: Path) -> None:
    study = settings.model_copy(update={"definition": DEFAULT_DEFINITION_PATH, "cache_dir": cache})
    with TestClient(create_app(study)) as client:
        assert client.get("/admin/pilot", follow_redirects=False).status_code == 303  # sign in
        sign_in(client)
        empty = client.get("/admin/pilot")
        assert empty.status_code == 200 and "No power simulation yet" in empty.text
        token = csrf_token(client, "/admin/pilot")
        form = {"csrf_token": token, "runs": "5", "seed": "1", "observer": "goal_inference"}
        for sizes, message in (
            ("", "at least one"),
            ("10 x", "each sample size is a whole number"),
            ("1", "must lie in 2.."),
            ("5 5", "each sample size once"),
        ):
            bad = client.post("/admin/pilot/power", data={**form, "sizes": sizes})
            assert bad.status_code == 422 and message in bad.text, sizes
        unknown = client.post("/admin/pilot/power", data={**form, "sizes": "5", "observer": "x"})
        assert unknown.status_code == 422 and "unknown observer" in unknown.text
        no_csrf = client.post("/admin/pilot/power", data={**form, "csrf_token": "", "sizes": "5"})
        assert no_csrf.status_code == 403
        started = client.post(
            "/admin/pilot/power", data={**form, "sizes": "4 8"}, follow_redirects=False
        )
        assert started.status_code == 303
        running = client.get("/admin/pilot")
        assert 'data-refresh-s="2"' in running.text or "Simulation 1" in running.text
        assert client.app.state.services.power_jobs.wait(240) == 0  # type: ignore[attr-defined]
        page = client.get(started.headers["location"])  # the address the form went back to
        assert "Simulation 1: 5 studies per sample size" in page.text
        assert "n = 4" in page.text and "n = 8" in page.text and "data-refresh-s" not in page.text
        assert "Power simulation started" not in page.text  # done: the message has gone
        # The form keeps what was just run, and so does the command it offers.
        assert 'name="sizes" value="4 8"' in page.text and 'name="seed" value="1"' in page.text
        assert '<option value="goal_inference" selected>' in page.text
        assert "--n 4 8 --runs 5 --seed 1 --observer goal_inference" in page.text
        # Shapiro-Wilk is a normality check, listed apart, not a test with a power.
        power_table = page.text.split("<h3>Normality checks</h3>")[0]
        assert "Shapiro" not in power_table.split('<table class="analysis">')[-1]
        assert "Normality checks" in page.text
        # H2 as the Analysis page has it: the study's first-listed planner vs the second, by
        # their display names, the effect's sign in one sentence under the table.
        assert "Potential field (entropy-scaled) vs Bodden et al." in page.text
        assert "bodden vs potential_field" not in page.text
        assert "Effect: rank-biserial correlation, positive when the first-named condition" in (
            page.text
        )
        assert "treats rankings as independent, as the paper did" in page.text
        figure = client.get("/admin/pilot/power/1.png")
        assert figure.status_code == 200 and figure.content[:8] == b"\x89PNG\r\n\x1a\n"
        assert client.get("/admin/pilot?run=99").status_code == 404
        assert client.get("/admin/pilot/power/99.png").status_code == 404


def test_the_power_figure_explains_its_lines_and_says_it_is_simulated(
    runtime: StudyRuntime,
) -> None:
    from matplotlib.text import Text

    from app.experimenter.power.figure import TARGET_POWER, power_figure

    result = power.power_curves(runtime, ns=(4, 6), runs=3, seed=1)
    fig = power_figure(result)
    axes = fig.get_axes()
    assert len(axes) == 3  # H1 Mann-Whitney, H1 paired (added), H2
    assert "as the paper did" in axes[0].get_title() and "added" in axes[1].get_title()
    assert "Potential field (entropy-scaled) vs Bodden et al." in axes[2].get_title()
    for ax in axes:
        assert ax.get_xlabel() == "participants (n)" and ax.get_ylabel().startswith("power")
        assert ax.get_legend() is not None  # the colours: which cell each line is
    (styles,) = fig.legends  # the line styles: outcome, and the target power
    labels = [t.get_text() for t in styles.get_texts()]
    assert labels == ["outcome: first rank", "outcome: score", "outcome: top-1 accuracy",
                      f"target power {TARGET_POWER}"]  # fmt: skip
    drawn = {line.get_linestyle() for ax in axes for line in ax.get_lines()}
    assert drawn == {handle.get_linestyle() for handle in styles.legend_handles}
    texts = [t.get_text() for t in fig.findobj(Text)]
    assert "SIMULATED DATA" in texts
    assert not any("potential_field" in t or "bodden" in t for t in texts)  # display names


def test_h2_follows_the_definitions_planner_order(motions: power_study.StudyMotions) -> None:
    # The same motions with the planners listed the other way round: the label and the sign flip.
    backwards = replace(motions, planner_order=tuple(reversed(motions.planner_order)))
    rankings = simulate_rankings(motions.seen, ObserverParams(), 2 * 12, np.random.default_rng(4))
    scores, correct = power_study.score_rankings(rankings, motions)
    shape = (2, 12, *scores.shape[1:])
    args = (scores.reshape(shape), correct.reshape(shape))

    def h2(study: power_study.StudyMotions) -> dict[tuple[str, str, str], analysis.TestResult]:
        tests = batched_tests.batch_tests(*args, study)[0]
        return {(t.block, t.section, t.test): t for t in tests if t.hypothesis == "H2"}

    forward, backward = h2(motions), h2(backwards)
    assert motions.planner_order == ("potential_field", "bodden")
    assert {t.planner for t in forward.values()} == {"potential_field vs bodden"}
    assert {t.planner for t in backward.values()} == {"bodden vs potential_field"}
    for key, f in forward.items():
        assert f.p_value == pytest.approx(backward[key].p_value)
        assert f.effect_size == pytest.approx(-backward[key].effect_size)
    reversed_result = PowerResult(
        ns=(4,), runs=1, seed=0, observer="random", params={}, study_hash="",
        tests=(power_result.TestKey("H2", "cluttered", "bodden vs potential_field", "1", "t"),),
        power=np.zeros((1, 1)), power_holm=np.zeros((1, 1)), effect=np.zeros((1, 1)),
        seconds=1.0, simulated=4,
    )  # fmt: skip
    text = effect_sign(reversed_result)
    assert "Bodden et al., the study's first-listed planner, in H2" in text
