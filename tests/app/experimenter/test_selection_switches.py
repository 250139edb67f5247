"""The selection as a choice: the Analysis page, the Downloads page and zip, and the report and
export commands take the same switches; an empty selection says who exists and which switch
includes them; the offered commands carry the ticked switches; bad flags are refused."""

from __future__ import annotations

import csv
import io
import zipfile
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.__main__ import main
from app.core.config import Settings
from app.experimenter.analysis import Selection
from app.experimenter.selection import SWITCHES, Person, command, left_out, nobody_message, query
from tests.support.admin_session import sign_in, signed_link
from tests.support.bot import walk


def _rows(data: bytes) -> list[dict[str, str]]:
    return list(csv.DictReader(io.StringIO(data.decode("utf-8"))))


def test_the_switches_are_one_list() -> None:
    every = Selection(**{s.field: True for s in SWITCHES})
    assert command("report", Selection()) == "python -m app report --out DIR"
    assert command("export", every) == (
        "python -m app export --out DIR --include-pilots --include-simulated "
        "--include-excluded --include-incomplete"
    )
    assert query(Selection(include_simulated=True, include_excluded=True)) == (
        "simulated=1&excluded=1"
    )


def test_who_is_left_out_and_what_includes_them() -> None:
    people = [Person("simulated", "completed", False, True)] * 30 + [
        Person("live", "in_progress", False, False),
        Person("pilot", "in_progress", True, True),
        Person("live", "completed", False, False),  # selected, no rankings
    ]
    groups = left_out(people, Selection())
    words = nobody_message(groups, Selection(), n_participants=len(people))
    assert "30 simulated participants, completed (30 with rankings): --include-simulated" in words
    assert "1 live participant, in progress (none with rankings): --include-incomplete" in words
    assert (
        "1 pilot participant, in progress, excluded (1 with rankings): --include-pilots "
        "--include-excluded --include-incomplete" in words
    )
    page = nobody_message(groups, Selection(), n_participants=len(people), page=True)
    assert "tick “include simulated”" in page and "--include" not in page
    assert left_out(people, Selection(include_simulated=True))[0].kind == "pilot"
    assert "no participants yet" in nobody_message((), Selection(), n_participants=0)
    assert "none has made a ranking" in nobody_message((), Selection(), n_participants=2)


def test_the_analysis_page_offers_the_command_with_its_switches(client: TestClient) -> None:
    walk(client, url_params=signed_link(client, "simulated"))
    sign_in(client)
    page = client.get("/admin/analysis")
    assert "<code>python -m app report --out DIR</code>" in page.text
    # Nobody live has completed: the page says who exists and which box includes them.
    assert "1 simulated participant, completed (1 with rankings): tick “include simulated”" in (
        page.text.replace("&#34;", '"')
    )
    ticked = client.get("/admin/analysis", params={"simulated": "1", "excluded": "1"})
    assert "<code>python -m app report --out DIR --include-simulated --include-excluded</code>" in (
        ticked.text
    )
    assert "No rankings match" not in ticked.text


def test_the_downloads_page_and_zip_take_the_switches(client: TestClient) -> None:
    walk(client, url_params=signed_link(client, "pilot"))
    sign_in(client)
    page = client.get("/admin/downloads")
    assert page.status_code == 200
    assert "<code>python -m app export --out DIR</code>" in page.text
    assert "The analysis parts will be empty" in page.text and "include pilots" in page.text
    ticked = client.get("/admin/downloads", params={"pilots": "1"})
    assert "<code>python -m app export --out DIR --include-pilots</code>" in ticked.text
    assert 'name="pilots" value="1" checked' in ticked.text
    assert "1 of 2 participant(s), 1 with rankings" in ticked.text  # and the bot's spare one
    assert "1 live participant, in progress (none with rankings): tick “include not " in (
        ticked.text
    )
    plain = zipfile.ZipFile(io.BytesIO(client.get("/admin/downloads/study-export.zip").content))
    described = _rows(plain.read("descriptives.csv"))
    assert len(described) == 1 and "--include-pilots" in described[0]["selection_note"]
    with_pilots = client.get("/admin/downloads/study-export.zip", params={"pilots": "1"})
    archive = zipfile.ZipFile(io.BytesIO(with_pilots.content))
    described = _rows(archive.read("descriptives.csv"))
    assert described and {r["include_pilots"] for r in described} == {"true"}
    assert {r["n_participants"] for r in described} == {"1"}


@pytest.fixture
def env(settings: Settings, monkeypatch: pytest.MonkeyPatch) -> Settings:
    for key, value in {
        "STUDY_DEFINITION": str(settings.definition),
        "STUDY_DATABASE_URL": settings.database_url,
        "STUDY_CACHE_DIR": str(settings.cache_dir),
    }.items():
        monkeypatch.setenv(key, value)
    return settings


def test_export_and_report_take_the_switches_and_say_who_exists(
    client: TestClient, env: Settings, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    walk(client, url_params=signed_link(client, "simulated"))
    assert main(["export", "--out", str(tmp_path / "plain")]) == 0
    out = capsys.readouterr().out
    assert "Note: No rankings match the selection" in out and "--include-simulated" in out
    assert main(["export", "--out", str(tmp_path / "sim"), "--include-simulated"]) == 0
    out = capsys.readouterr().out
    assert "Note:" not in out and "live, simulated participants" in out
    with (tmp_path / "sim" / "descriptives.csv").open(encoding="utf-8") as f:
        assert {r["include_simulated"] for r in csv.DictReader(f)} == {"true"}
    assert main(["report", "--out", str(tmp_path / "report")]) == 0
    out = capsys.readouterr().out
    assert "Note: No rankings match" in out and "--include-simulated" in out
    html = (tmp_path / "report" / "analysis-report.html").read_text(encoding="utf-8")
    assert "--include-simulated" in html and (tmp_path / "report" / "descriptives.csv").exists()


def test_bad_flags_and_outputs_are_refused_clearly(
    env: Settings, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for args in (
        ["export", "--out", str(tmp_path / "x"), "--include-simulatd"],
        ["report", "--out", str(tmp_path / "y"), "--include-everyone"],
        ["export", "--out", str(tmp_path / "x"), "--include"],  # ambiguous
    ):
        with pytest.raises(SystemExit) as stopped:
            main(args)
        assert stopped.value.code == 2
        err = capsys.readouterr().err
        assert "unrecognized arguments" in err or "ambiguous option" in err, err
    (tmp_path / "file").write_text("x")
    assert main(["report", "--out", str(tmp_path / "file")]) == 2
    assert "is a file" in capsys.readouterr().err
    missing = f"sqlite:///{tmp_path / 'nothing.db'}"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("STUDY_DATABASE_URL", missing)
        assert main(["report", "--out", str(tmp_path / "r")]) == 2
    assert "not migrated" in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "r").exists()
