"""The exports on a database filled by the scripted participant: files, columns, row counts,
scores, formula escaping, hashed external ids, the codebook, the command and the download."""

from __future__ import annotations

import csv
import io
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from app.core.config import Settings
from app.core.db import Database
from app.experimenter import columns
from app.experimenter.analysis import Selection
from app.experimenter.csvfile import cell
from app.experimenter.dataset import load_frames
from app.experimenter.export import FILES, ExportRefused, write_export
from app.experimenter.scores import score_ranking
from app.study.runtime import StudyRuntime
from tests.support.admin_session import sign_in, signed_link
from tests.support.bot import walk
from tests.support.paths import REPO_ROOT, SMALL_STUDY

INJECTION = '=HYPERLINK("http://example.invalid","x")'
ROOT = REPO_ROOT


def _db_and_runtime(client: TestClient) -> tuple[Database, StudyRuntime]:
    return client.app.state.services.db, client.app.state.services.runtime  # type: ignore[attr-defined]


def _read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


def _set_open_answer(db: Database, text: str) -> None:
    from sqlalchemy import select

    from app.models import Answer

    with db.write() as session:
        for answer in session.scalars(select(Answer).where(Answer.kind == "question")):
            answer.value = {key: text for key in answer.value}


def test_every_file_with_its_columns_and_rows(client: TestClient, tmp_path: Path) -> None:
    completer = walk(client, url_params={"PROLIFIC_PID": "pp-123"})
    walk(client, decline=True)
    walk(client, url_params=signed_link(client, "pilot"))
    db, runtime = _db_and_runtime(client)
    _set_open_answer(db, INJECTION)
    report = write_export(db, runtime, tmp_path / "out")
    names = sorted(p.name + ("/" if p.is_dir() else "") for p in (tmp_path / "out").iterdir())
    assert names == sorted(FILES)
    analysis = _read_csv(tmp_path / "out" / "analysis.csv")
    selection = [c.name for c in columns.SELECTION_COLUMNS]
    assert analysis and list(analysis[0]) == [
        *(c.name for c in columns.ANALYSIS_COLUMNS),
        *selection,
    ]
    assert {r["selection"] for r in analysis} == {Selection().words}
    assert {r["include_pilots"] for r in analysis} == {"false"}
    described = _read_csv(tmp_path / "out" / "descriptives.csv")
    size = runtime.definition.ranking_size
    assert list(described[0]) == [c.name for c in columns.descriptive_columns(size)]
    assert len(described) == len(runtime.definition.rank_after_sections)  # 1 block, 1 planner
    assert {r["n_participants"] for r in described} == {"1"}  # the completer, not the pilot
    assert {f.suffix for f in (tmp_path / "out" / "figures").iterdir()} == {".png", ".svg"}
    responses = _read_csv(tmp_path / "out" / "responses.csv")
    assert list(responses[0]) == [c.name for c in columns.response_columns(size)]
    # Two walked to the end (completer, pilot), each ranking after every ranked section;
    # the bot also enrols a spare participant per walk who ranks nothing.
    per_person = runtime.definition.n_trials * len(runtime.definition.rank_after_sections)
    assert len(responses) == 2 * per_person == report.rows["responses.csv"]
    assert {r["kind"] for r in responses} == {"live", "pilot"}
    assert {r["is_pilot"] for r in responses if r["kind"] == "pilot"} == {"true"}
    practice = [r for r in responses if r["is_practice"] == "true"]
    assert practice and all(r["trial_number"] == "" for r in practice)
    assert all(r["submitted_at"].endswith("Z") and "T" in r["submitted_at"] for r in responses)
    people = _read_csv(tmp_path / "out" / "participants.csv")
    assert len(people) == report.participants == 6  # 3 walks, each with a spare enrolment
    assert {p["status"] for p in people} == {"completed", "declined", "in_progress"}
    assert all(p["participant_id"].startswith("P") for p in people)
    tokens = {completer.token}
    text = "".join(
        (tmp_path / "out" / name).read_text(encoding="utf-8") for name in FILES if "." in name
    )
    assert not any(token in text for token in tokens)  # never the token
    events = _read_csv(tmp_path / "out" / "events.csv")
    assert events and all(isinstance(json.loads(e["detail"]), dict) for e in events)
    data = json.loads((tmp_path / "out" / "data.json").read_text(encoding="utf-8"))
    assert len(data["participants"]) == 6
    study = json.loads((tmp_path / "out" / "study.json").read_text(encoding="utf-8"))
    assert study["study_hash"] == runtime.definition.hash
    assert all(layout["objects"] for layout in study["layouts"].values())


def test_the_check_says_who_saw_the_3d_view_drawn_in_software(
    client: TestClient, tmp_path: Path
) -> None:
    screen = {"webgl": True, "width": 1400, "height": 900}
    tokens = []
    for check in ({**screen, "software_gl": True}, {**screen, "software_gl": False}, screen):
        token = client.post("/api/participants", json={}).json()["token"]
        for step, value in enumerate(({"agree": True}, check)):
            answered = client.post(
                f"/api/participants/{token}/answers", json={"step": step, "value": value}
            )
            assert answered.status_code == 201, answered.text
        tokens.append(token)
    db, runtime = _db_and_runtime(client)
    write_export(db, runtime, tmp_path / "out")
    people = _read_csv(tmp_path / "out" / "participants.csv")
    # Enrolment order: software, hardware, a browser that did not say.
    assert [p["check_software_gl"] for p in people] == ["true", "false", ""]
    assert all(p["check_webgl"] == "true" for p in people)


def test_scores_in_the_export_are_the_scores_of_the_rankings(
    client: TestClient, tmp_path: Path
) -> None:
    walk(client)
    db, runtime = _db_and_runtime(client)
    write_export(db, runtime, tmp_path / "out")
    size = runtime.definition.ranking_size
    for row in _read_csv(tmp_path / "out" / "responses.csv"):
        layout = runtime.layouts[row["block"]]
        ids = [int(row[f"rank_{k}_id"]) for k in range(1, size + 1)]
        positions = {o.id: o.position for o in layout.objects}
        expected = score_ranking(ids, int(row["target_id"]), positions)
        assert float(row["rank_distance_score"]) == pytest.approx(expected.score)
        assert row["correct"] == ("true" if expected.correct else "false")
        assert row["target_rank"] == (str(expected.target_rank) if expected.target_rank else "")
        labels = {o.id: o.label for o in layout.objects}
        assert [row[f"rank_{k}"] for k in range(1, size + 1)] == [labels[i] for i in ids]
        assert 0 < float(row["section_end_time_fraction"]) < 1
        assert 0 < float(row["section_end_path_fraction"]) < 1


def test_formulas_are_escaped_and_external_ids_hashed(client: TestClient, tmp_path: Path) -> None:
    walk(client, url_params={"PROLIFIC_PID": "pp-123", "note": "-1+1"})
    db, runtime = _db_and_runtime(client)
    _set_open_answer(db, INJECTION)
    write_export(db, runtime, tmp_path / "hashed")
    write_export(db, runtime, tmp_path / "again")
    write_export(db, runtime, tmp_path / "plain", with_external_ids=True)
    hashed = _read_csv(tmp_path / "hashed" / "participants.csv")
    person = next(p for p in hashed if p["external_id"])
    assert "pp-123" not in (tmp_path / "hashed" / "participants.csv").read_text()
    assert "pp-123" not in (tmp_path / "hashed" / "data.json").read_text()
    assert person["url_PROLIFIC_PID"] != "pp-123" and len(person["url_PROLIFIC_PID"]) == 16
    again = next(p for p in _read_csv(tmp_path / "again" / "participants.csv") if p["external_id"])
    assert again["external_id"] == person["external_id"]  # the same key every time
    plain = next(p for p in _read_csv(tmp_path / "plain" / "participants.csv") if p["external_id"])
    assert plain["external_id"] == "PROLIFIC_PID:pp-123" and plain["url_PROLIFIC_PID"] == "pp-123"
    open_column = runtime.definition.questions[0].id
    assert person[open_column] == "'" + INJECTION
    assert person["url_note"] == "'-1+1"


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        ("=1+1", "'=1+1"),
        ("+1", "'+1"),
        ("-x", "'-x"),
        ("@SUM(A1)", "'@SUM(A1)"),
        ("\tx", "'\tx"),
        ("\rx", "'\rx"),
        ("plain", "plain"),
        (-0.5, "-0.5"),  # numbers are numbers
        (3, "3"),
        (True, "true"),
        (None, ""),
        ({"b": 1, "a": "=x"}, '{"a": "=x", "b": 1}'),  # JSON cells start with a brace
    ],
)
def test_cells(value: Any, expected: str) -> None:
    assert cell(value) == expected


def test_the_codebook_describes_every_column_of_every_file(
    client: TestClient, tmp_path: Path
) -> None:
    walk(client, url_params={"PROLIFIC_PID": "x1"})
    db, runtime = _db_and_runtime(client)
    write_export(db, runtime, tmp_path / "out")
    book = _read_csv(tmp_path / "out" / "codebook.csv")
    assert list(book[0]) == ["file", "name", "type", "unit", "allowed", "description"]
    described = {(r["file"], r["name"]) for r in book}
    assert all(r["description"] for r in book)
    for name in (
        "responses.csv",
        "participants.csv",
        "events.csv",
        "analysis.csv",
        "descriptives.csv",
    ):
        with (tmp_path / "out" / name).open(encoding="utf-8", newline="") as f:
            header = next(csv.reader(f))
        assert {(name, column) for column in header} <= described, name


def test_an_export_never_overwrites(client: TestClient, tmp_path: Path) -> None:
    db, runtime = _db_and_runtime(client)
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "keep.txt").write_text("mine")
    with pytest.raises(ExportRefused, match="not an empty folder"):
        write_export(db, runtime, tmp_path / "full")
    assert (tmp_path / "full" / "keep.txt").read_text() == "mine"
    write_export(db, runtime, tmp_path / "empty")  # no participants: headers only
    assert _read_csv(tmp_path / "empty" / "responses.csv") == []


def test_the_frames_for_the_analysis(client: TestClient) -> None:
    walk(client)
    db, runtime = _db_and_runtime(client)
    with db.read() as session:
        responses, participants = load_frames(session, runtime)
    assert len(participants) == 2 and set(participants["status"]) == {"completed", "in_progress"}
    ranked = len(runtime.definition.rank_after_sections)
    assert len(responses) == runtime.definition.n_trials * ranked
    assert responses["rank_distance_score"].notna().all()


def _run_app(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "app", *args],
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=300,
    )


@pytest.mark.slow
def test_the_export_command(settings: Settings, tmp_path: Path) -> None:
    env = {
        "STUDY_DATABASE_URL": settings.database_url,
        "STUDY_DEFINITION": str(SMALL_STUDY),
        "STUDY_CACHE_DIR": str(settings.cache_dir),
    }
    done = _run_app(["export", "--out", str(tmp_path / "out")], env)
    assert done.returncode == 0, done.stderr
    assert "Exported 0 participants" in done.stdout
    again = _run_app(["export", "--out", str(tmp_path / "out")], env)
    assert again.returncode == 2 and "not an empty folder" in again.stderr
    missing = _run_app(
        ["export", "--out", str(tmp_path / "x")],
        {**env, "STUDY_DATABASE_URL": f"sqlite:///{tmp_path / 'nothing.db'}"},
    )
    assert missing.returncode == 2 and "not migrated" in missing.stderr
    assert not (tmp_path / "nothing.db").exists()


def test_the_downloads_page_and_its_zip(client: TestClient) -> None:
    walk(client, url_params={"PROLIFIC_PID": "zz-9"})
    refused = client.get("/admin/downloads/study-export.zip", follow_redirects=False)
    assert refused.status_code == 303
    sign_in(client)
    page = client.get("/admin/downloads")
    assert page.status_code == 200 and "responses.csv" in page.text
    response = client.get("/admin/downloads/study-export.zip")
    assert response.status_code == 200
    assert response.headers["content-type"] == "application/zip"
    assert "attachment" in response.headers["content-disposition"]
    archive = zipfile.ZipFile(io.BytesIO(response.content))
    names = {name.split("/")[0] + ("/" if "/" in name else "") for name in archive.namelist()}
    assert names == set(FILES)
    assert b"zz-9" not in archive.read("participants.csv")
    with_ids = client.get("/admin/downloads/study-export.zip?external_ids=true")
    plain = zipfile.ZipFile(io.BytesIO(with_ids.content))
    assert b"zz-9" in plain.read("participants.csv")
