"""The analysis' figures (valid PNG and SVG), the self-contained report and its command, and
the dashboard's Analysis page (sign-in, switches, with data, with none)."""

from __future__ import annotations

import csv
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pandas as pd
import pytest
from fastapi.testclient import TestClient
from matplotlib.figure import Figure
from matplotlib.text import Text

from app.api.routes import dashboard_analysis
from app.core.config import Settings
from app.experimenter import figures
from app.experimenter.analysis import CSV_COLUMNS, AnalysisResult, Selection, analyse
from app.experimenter.columns import SELECTION_COLUMNS
from app.experimenter.report import REPORT_FILE, write_report_files
from tests.support.admin_session import sign_in
from tests.support.analysis_data import participant_row, random_study, ranking_row
from tests.support.bot import walk
from tests.support.settings import ADMIN_PASSWORD

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
EXTERNAL = re.compile(r"""(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", re.IGNORECASE)


@pytest.fixture(scope="module")
def study() -> tuple[pd.DataFrame, pd.DataFrame]:
    return random_study(seed=3, n_participants=8)


def _valid_svg(data: bytes) -> bool:
    root = ET.fromstring(data)
    return root.tag.endswith("svg")


def test_write_figures_writes_valid_png_and_svg(
    study: tuple[pd.DataFrame, pd.DataFrame], tmp_path: Path
) -> None:
    result = analyse(*study, models=False)
    names = figures.write_figures(result, tmp_path / "figs")
    assert names == [f"{n}.{fmt}" for n in figures.FIGURES for fmt in ("png", "svg")]
    for name in names:
        data = (tmp_path / "figs" / name).read_bytes()
        if name.endswith(".png"):
            assert data.startswith(PNG_MAGIC) and len(data) > 5000
        else:
            assert _valid_svg(data)


def test_figures_without_data_and_with_one_planner(tmp_path: Path) -> None:
    empty = analyse(pd.DataFrame([ranking_row("p")]).iloc[0:0], pd.DataFrame(), models=False)
    for name in figures.FIGURES:
        assert figures.figure_png(empty, name).startswith(PNG_MAGIC)
    rows = [ranking_row("p1", planner="straight_line", section=s) for s in (1, 2)]
    one = analyse(pd.DataFrame(rows), pd.DataFrame([participant_row("p1")]), models=False)
    assert all(figures.figure_png(one, n).startswith(PNG_MAGIC) for n in figures.FIGURES)


def _texts(fig: Figure) -> list[str]:
    """Every text a reader sees in the figure: titles, axis labels, legends, captions."""
    return [t.get_text() for t in fig.findobj(Text) if t.get_visible() and t.get_text()]


def _study_result(
    study: tuple[pd.DataFrame, pd.DataFrame], *, simulated: bool = False
) -> AnalysisResult:
    responses, people = study
    if simulated:
        people = people.assign(kind="simulated")
    return analyse(responses, people, selection=Selection(include_simulated=simulated),
                   blocks=("uncluttered", "cluttered"), planners=("potential_field", "bodden"),
                   models=False, n_objects={"uncluttered": 5, "cluttered": 10})  # fmt: skip


def test_the_accuracy_figure_has_the_chance_line_n_and_the_selection(
    study: tuple[pd.DataFrame, pd.DataFrame],
) -> None:
    result = _study_result(study)
    fig = figures.accuracy_figure(result)
    axes = fig.get_axes()
    assert [ax.get_title().split("\n")[0] for ax in axes] == ["uncluttered", "cluttered"]
    for ax, objects in zip(axes, (5, 10), strict=True):
        (chance,) = [line for line in ax.get_lines() if line.get_gid() == figures.CHANCE_GID]
        assert set(chance.get_ydata()) == {1 / objects}  # 1 / the layout's objects
        assert "n = 8 participants" in ax.get_title()
        assert ax.get_xlabel() and ax.get_ylabel()  # every panel's axes, not only the first
    texts = _texts(fig)
    assert "chance 1/5" in texts and "chance 1/10" in texts
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend[:2] == ["Potential field (entropy-scaled)", "Bodden et al."]  # study order
    assert "95 % Wilson interval" in legend and any("chance" in t for t in legend)
    (caption,) = [t for t in fig.texts if t.get_gid() == "caption"]
    assert result.selection.words in caption.get_text() and "8 live" in caption.get_text()
    assert figures.SIMULATED not in texts


@pytest.mark.parametrize("name", figures.FIGURES)
def test_every_figure_labels_every_axis_and_names_planners_for_people(
    study: tuple[pd.DataFrame, pd.DataFrame], name: str
) -> None:
    fig = figures.BUILDERS[name](_study_result(study))
    for ax in fig.get_axes():
        assert ax.get_xlabel() and ax.get_ylabel(), (name, ax.get_title())
        assert "n = 8 participants" in ax.get_title()
    texts = " ".join(_texts(fig))
    assert "Potential field (entropy-scaled)" in texts and "Bodden et al." in texts
    assert "potential_field" not in texts and "bodden" not in texts  # no raw ids
    assert "Selection: live participants" in texts
    assert fig.legends  # line and box styles explained


@pytest.mark.parametrize("name", figures.FIGURES)
def test_a_figure_of_simulated_participants_only_says_so_across_it(
    study: tuple[pd.DataFrame, pd.DataFrame], name: str
) -> None:
    simulated = _study_result(study, simulated=True)
    assert simulated.only_simulated and simulated.kinds == (("simulated", 8),)
    marks = [t for t in figures.BUILDERS[name](simulated).texts if t.get_gid() == "simulated"]
    assert [t.get_text() for t in marks] == [figures.SIMULATED]
    assert "8 simulated" in figures.caption(simulated)
    # One live participant among them: no mark (the caption says who is in it).
    responses, people = study
    people = people.assign(kind="simulated")
    people.loc[0, "kind"] = "live"
    mixed = analyse(responses, people, selection=Selection(include_simulated=True), models=False)
    assert not mixed.only_simulated
    assert not [t for t in figures.BUILDERS[name](mixed).texts if t.get_gid() == "simulated"]


def test_the_chance_line_comes_from_the_studys_layouts() -> None:
    from app.experimenter.report import layout_sizes
    from app.study.definition_loader import load_definition

    assert layout_sizes(load_definition()) == {"uncluttered": 5, "cluttered": 20}
    assert layout_sizes(None) == {}


def test_unknown_figure_or_format() -> None:
    result = analyse(pd.DataFrame([ranking_row("p")]), pd.DataFrame(), models=False)
    with pytest.raises(KeyError):
        figures.figure_png(result, "nope")
    with pytest.raises(ValueError):
        figures.figure_bytes(result, "scores", "gif")


def test_the_report_is_self_contained(
    study: tuple[pd.DataFrame, pd.DataFrame], tmp_path: Path
) -> None:
    page = write_report_files(tmp_path / "report", *study, None).page
    assert page.name == REPORT_FILE
    html = page.read_text(encoding="utf-8")
    assert not EXTERNAL.search(html), EXTERNAL.search(html)
    assert "<link" not in html and "<script" not in html
    assert html.count('src="data:image/png;base64,') == len(figures.FIGURES)
    for words in ("Descriptives", "Mann", "Wilcoxon", "Shapiro", "added, not in the paper",
                  "variational Bayes", "uncluttered vs cluttered", "Mann-Whitney U (first rank)",
                  "treats rankings as independent, as the paper did", "Bodden et al.",
                  "Effect: rank-biserial correlation", "Selection: live participants",
                  "Reference levels"):  # fmt: skip
        assert words in html, words
    with (tmp_path / "report" / "analysis.csv").open(encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == [*CSV_COLUMNS, *(c.name for c in SELECTION_COLUMNS)]
    assert {r["selection"] for r in rows} == {Selection().words}
    described = pd.read_csv(tmp_path / "report" / "descriptives.csv")
    assert len(described) == len(analyse(*study, models=False).descriptives)
    assert {r["test"] for r in rows} >= {"Mann-Whitney U", "mixed linear", "mixed logistic",
                                         "Mann-Whitney U (first rank)",
                                         "Wilcoxon signed-rank (first rank)"}  # fmt: skip
    assert {r["origin"] for r in rows if r["test"] == "Wilcoxon signed-rank (first rank)"} == {
        "added, not in the paper: within subjects, paired on participant means",  # H1
        "the paper's test and reading (first rank)",  # H2
    }
    assert len(list((tmp_path / "report" / "figures").iterdir())) == 6


def test_the_report_without_rankings(tmp_path: Path) -> None:
    page = write_report_files(
        tmp_path, pd.DataFrame([ranking_row("p")]).iloc[0:0], pd.DataFrame(), None
    ).page
    html = page.read_text(encoding="utf-8")
    assert "nothing to analyse" in html and not EXTERNAL.search(html)


def test_the_report_command(client: TestClient, tmp_path: Path, settings: Settings) -> None:
    from app.__main__ import main

    walk(client)
    env = {
        "STUDY_DEFINITION": str(settings.definition),
        "STUDY_DATABASE_URL": settings.database_url,
        "STUDY_CACHE_DIR": str(settings.cache_dir),
    }
    with pytest.MonkeyPatch.context() as mp:
        for key, value in env.items():
            mp.setenv(key, value)
        assert main(["report", "--out", str(tmp_path / "out"), "--include-pilots"]) == 0
    html = (tmp_path / "out" / REPORT_FILE).read_text(encoding="utf-8")
    assert "1 participants" in html and "pilot" in html and not EXTERNAL.search(html)


# --- the dashboard page ------------------------------------------------------------------


def test_the_page_and_figures_need_a_sign_in(client: TestClient) -> None:
    for path in ("/admin/analysis", "/admin/analysis/figures/scores.png"):
        response = client.get(path, follow_redirects=False)
        assert response.status_code == 303 and "/admin/login" in response.headers["location"]


def test_the_page_without_participants(client: TestClient) -> None:
    sign_in(client)
    page = client.get("/admin/analysis")
    assert page.status_code == 200
    assert "no participants yet" in page.text
    assert 'aria-current="page">Analysis' in page.text


def test_the_page_with_a_walked_participant(client: TestClient) -> None:
    walk(client)  # one block, one planner: descriptives, no H1/H2 (noted)
    sign_in(client)
    page = client.get("/admin/analysis")
    assert page.status_code == 200, page.text[:500]
    assert "Descriptives" in page.text and "Straight line" in page.text  # its display name
    assert "H2 needs two planners" in page.text
    assert "<script" not in page.text and "style=" not in page.text
    for name in figures.FIGURES:
        assert f'src="/admin/analysis/figures/{name}.png"' in page.text
        image = client.get(f"/admin/analysis/figures/{name}.png")
        assert image.status_code == 200 and image.content.startswith(PNG_MAGIC)
        assert image.headers["content-type"] == "image/png"
    assert client.get("/admin/analysis/figures/nope.png").status_code == 404


def test_the_page_with_a_whole_study_and_the_switches(
    client: TestClient, monkeypatch: pytest.MonkeyPatch, study: tuple[pd.DataFrame, pd.DataFrame]
) -> None:
    responses, people = study
    people = people.copy()
    people.loc[0, "kind"] = "pilot"
    responses = responses.copy()
    monkeypatch.setattr(dashboard_analysis, "load_frames", lambda _s, _r: (responses, people))
    sign_in(client)
    page = client.get("/admin/analysis")
    assert page.status_code == 200
    assert "rankings of 7 participants" in page.text
    assert "Mann-Whitney U" in page.text and "Wilcoxon signed-rank (mean score)" in page.text
    # The paper's first-rank tests, the added within-subjects H1, each labelled.
    assert "Mann-Whitney U (first rank)" in page.text
    assert "Wilcoxon signed-rank (first rank)" in page.text
    assert "treats rankings as independent, as the paper did" in page.text
    assert 'class="tag">added, not in the paper' in page.text
    # Planners by their display names, the effect's sign in one sentence, who is in a figure.
    assert "Bodden et al. vs Potential field (entropy-scaled)" in page.text
    assert "bodden vs potential_field" not in page.text
    assert "Effect: rank-biserial correlation, positive when the first-named condition" in page.text
    assert "Selection: live participants; completed" in page.text
    assert "mixed logistic" not in page.text and "Not fitted" in page.text  # asked for below
    fitted = client.get("/admin/analysis", params={"models": "1"})
    assert "mixed logistic" in fitted.text and "variational Bayes" in fitted.text
    with_pilots = client.get("/admin/analysis", params={"pilots": "1"})
    assert "rankings of 8 participants" in with_pilots.text
    assert 'name="pilots" value="1" checked' in with_pilots.text
    assert 'src="/admin/analysis/figures/accuracy.png?pilots=1"' in with_pilots.text
    image = client.get("/admin/analysis/figures/accuracy.png", params={"pilots": "1"})
    assert image.status_code == 200 and image.content.startswith(PNG_MAGIC)
    assert Selection(include_pilots=True).words.startswith("live, pilot participants")


def test_the_analysis_is_kept_until_the_data_change() -> None:
    from app.experimenter.analysis_cache import AnalysisCache

    cache = AnalysisCache(kept=2)
    calls: list[str] = []

    def compute(value: str) -> str:
        calls.append(value)
        return value

    assert cache.get(("v1", "all"), lambda: compute("a")) == "a"
    assert cache.get(("v1", "all"), lambda: compute("b")) == "a"  # kept
    assert cache.get(("v2", "all"), lambda: compute("c")) == "c"  # the data changed
    cache.get(("v3", "all"), lambda: compute("d"))
    assert cache.get(("v1", "all"), lambda: compute("e")) == "e"  # the oldest was dropped
    assert calls == ["a", "c", "d", "e"]
    with pytest.raises(ValueError, match="kept must be at least 1"):
        AnalysisCache(kept=0)


def test_the_data_version_changes_with_rankings_and_exclusions(client: TestClient) -> None:
    from app.experimenter.analysis_cache import data_version

    db = client.app.state.services.db  # type: ignore[attr-defined]
    with db.read() as s:
        empty = data_version(s)
    token = client.post("/api/participants", json={}).json()["token"]
    with db.read() as s:
        enrolled = data_version(s)
    client.post(
        f"/api/admin/participants/{token}/exclude",
        json={"reason": "x"},
        auth=("admin", ADMIN_PASSWORD),
    )
    with db.read() as s:
        excluded = data_version(s)
    assert len({empty, enrolled, excluded}) == 3
