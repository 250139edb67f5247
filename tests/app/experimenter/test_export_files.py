"""The export's files without traps: every CSV read with pandas' defaults invents no missing
value and R's settings find exactly the empty cells; the codebook covers every value of every
file; numbers stay numbers (18, not 18.0; a declined number in <id>_declined); descriptives.csv
and the selection in columns; data.json and study.json valid under their JSON Schemas."""

from __future__ import annotations

import csv
import io
import json
import math
from datetime import datetime
from pathlib import Path
from typing import Any

import jsonschema
import pandas as pd
import pytest
from fastapi.testclient import TestClient
from pandas._libs.parsers import STR_NA_VALUES
from sqlalchemy import select

from app.core.db import Database
from app.experimenter.analysis import Selection
from app.experimenter.csvfile import MISSING_WORDS, cell
from app.experimenter.export import FILES, write_export
from app.experimenter.schemas import DATA_SCHEMA, STUDY_SCHEMA
from app.models import Answer
from app.study.definition import PREFER_NOT_TO_SAY
from app.study.definition_loader import load_definition
from app.study.runtime import StudyRuntime
from tests.support.admin_session import signed_link
from tests.support.bot import walk
from tests.support.paths import REPO_ROOT

TRAPS = ("None", "NA", "null", "N/A", "nan", "NULL", "#N/A", "-NaN", "<NA>")


def _db_and_runtime(client: TestClient) -> tuple[Database, StudyRuntime]:
    return client.app.state.services.db, client.app.state.services.runtime  # type: ignore[attr-defined]


def _raw(path: Path) -> list[dict[str, str]]:
    with path.open(encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


def _answer(db: Database, kind: str, token_index: int, value: dict[str, Any]) -> None:
    """Replace the `kind` answer of the token_index-th participant who has one."""
    with db.write() as session:
        answers = list(session.scalars(select(Answer).where(Answer.kind == kind)))
        answers[token_index].value = value


def _study_with_traps(client: TestClient) -> tuple[Database, StudyRuntime]:
    """A completer who gives an age and words a reader might take for missing, one who
    declines the age, a decliner and a pilot."""
    walk(client, url_params={"PROLIFIC_PID": "pp-1", "note": "NA", "other": "None"})
    walk(client, url_params={"PROLIFIC_PID": "pp-2"})
    walk(client, decline=True)
    walk(client, url_params=signed_link(client, "pilot"))
    db, runtime = _db_and_runtime(client)
    _answer(db, "question", 0, {"more_legible": "None"})
    _answer(db, "question", 1, {"more_legible": "NA"})
    _answer(db, "demographics", 0, {"age": 18.0, "gender": "Self-described",
                                    "gender_text": "null", "handedness": "Left"})  # fmt: skip
    return db, runtime


@pytest.fixture
def export(client: TestClient, tmp_path: Path) -> Path:
    db, runtime = _study_with_traps(client)
    write_export(db, runtime, tmp_path / "out")
    return tmp_path / "out"


def _csv_files(folder: Path) -> list[Path]:
    found = sorted(folder.glob("*.csv"))
    assert {p.name for p in found} == {f for f in FILES if f.endswith(".csv")}
    return found


def test_pandas_defaults_invent_no_missing_value_and_r_settings_find_the_empty_cells(
    export: Path,
) -> None:
    for path in _csv_files(export):
        raw = _raw(path)
        assert raw, path.name
        defaults = pd.read_csv(path)
        r_like = pd.read_csv(path, keep_default_na=False, na_values=[""])  # readr: na = ""
        assert list(defaults.columns) == list(raw[0]), path.name
        for i, row in enumerate(raw):
            for column, text in row.items():
                where = f"{path.name} row {i} {column} = {text!r}"
                if text:
                    assert not pd.isna(defaults.at[i, column]), where
                    assert not pd.isna(r_like.at[i, column]), where
                else:
                    assert pd.isna(r_like.at[i, column]), where
    people = _raw(export / "participants.csv")
    assert {p["more_legible"] for p in people} >= {"'None", "'NA"}  # escaped, as formulas are
    assert any(p["url_note"] == "'NA" for p in people)


def _parses(kind: str, text: str) -> bool:
    try:
        if kind == "integer":
            return str(int(text)) == text  # 18, never 18.0
        if kind == "number":
            return math.isfinite(float(text))
        if kind == "boolean":
            return text in ("true", "false")
        if kind == "time":
            return text.endswith("Z") and datetime.fromisoformat(text).tzinfo is not None
        if kind == "json":
            return isinstance(json.loads(text), dict | list)
    except ValueError:
        return False
    return kind == "string"


def test_the_codebook_covers_every_value_of_every_file(export: Path) -> None:
    book = _raw(export / "codebook.csv")
    by_file: dict[str, dict[str, dict[str, str]]] = {}
    for entry in book:
        by_file.setdefault(entry["file"], {})[entry["name"]] = entry
    for path in _csv_files(export):
        if path.name == "codebook.csv":
            continue
        described = by_file[path.name]
        for i, row in enumerate(_raw(path)):
            for column, text in row.items():
                entry = described[column]
                if not text:
                    continue
                where = f"{path.name} row {i} {column} = {text!r} ({entry['type']})"
                assert _parses(entry["type"], text), where
                if entry["allowed"]:
                    assert text in entry["allowed"].split("|"), (
                        where + f" not in {entry['allowed']}"
                    )
    participants = by_file["participants.csv"]
    assert participants["gender"]["allowed"].split("|")[-1] == PREFER_NOT_TO_SAY
    assert PREFER_NOT_TO_SAY in participants["handedness"]["allowed"].split("|")
    assert participants["age"]["type"] == "number" and not participants["age"]["allowed"]
    assert participants["age_declined"]["type"] == "boolean"
    assert set(by_file["responses.csv"]["planner"]["allowed"].split("|")) == {"straight_line"}
    for name, schema in (("data.json", DATA_SCHEMA), ("study.json", STUDY_SCHEMA)):
        assert by_file[name] and all(schema in e["description"] for e in by_file[name].values())


def test_numbers_keep_their_type_and_a_declined_number_has_its_own_column(export: Path) -> None:
    people = _raw(export / "participants.csv")
    header = list(people[0])
    assert header.index("age_declined") == header.index("age") + 1
    completers = [p for p in people if p["status"] == "completed" and p["kind"] == "live"]
    assert [(p["age"], p["age_declined"]) for p in completers] == [("18", "false"), ("", "true")]
    assert all(p["age"] != PREFER_NOT_TO_SAY for p in people)
    declined = next(p for p in people if p["status"] == "declined")
    assert declined["age"] == declined["age_declined"] == ""  # never reached the page
    frame = pd.read_csv(export / "participants.csv")
    assert frame["age_declined"].dropna().tolist() == [False, True, True]  # and the pilot
    data = json.loads((export / "data.json").read_text(encoding="utf-8"))
    ages = [
        a["value"]["age"]
        for p in data["participants"]
        for a in p["answers"]
        if a["kind"] == "demographics"
    ]
    assert 18 in ages and all(not isinstance(a, float) for a in ages)
    assert {p["age"] for p in data["participants"] if p["age_declined"]} == {None}


def test_data_json_and_study_json_are_valid_under_their_schemas(export: Path) -> None:
    for data, schema in (("data.json", DATA_SCHEMA), ("study.json", STUDY_SCHEMA)):
        document = json.loads((export / data).read_text(encoding="utf-8"))
        rules = json.loads((export / schema).read_text(encoding="utf-8"))
        jsonschema.Draft202012Validator.check_schema(rules)
        jsonschema.Draft202012Validator(rules, format_checker=jsonschema.FormatChecker()).validate(
            document
        )
    rules = json.loads((export / DATA_SCHEMA).read_text(encoding="utf-8"))
    bad = json.loads((export / "data.json").read_text(encoding="utf-8"))
    bad["participants"][0]["age"] = "Prefer not to say"  # text in a number field
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, rules)


def test_descriptives_csv_holds_the_pages_descriptives_with_the_selection(
    client: TestClient, tmp_path: Path
) -> None:
    db, runtime = _study_with_traps(client)
    report = write_export(db, runtime, tmp_path / "all", selection=Selection(include_pilots=True))
    assert report.analysis_note == ""
    rows = _raw(tmp_path / "all" / "descriptives.csv")
    assert report.rows["descriptives.csv"] == len(rows) == 2  # one block, planner; 2 sections
    assert {r["n_participants"] for r in rows} == {"3"}  # two live completers and the pilot
    assert {r["include_pilots"] for r in rows} == {"true"}
    assert {r["selection"] for r in rows} == {Selection(include_pilots=True).words}
    for r in rows:
        assert 0 <= float(r["accuracy_low"]) <= float(r["accuracy"]) <= float(r["accuracy_high"])
        assert r["mean_balanced_distance_1"] and r["selection_note"] == ""
    tests = _raw(tmp_path / "all" / "analysis.csv")
    assert {r["include_pilots"] for r in tests} == {"true"}


def test_an_empty_selection_says_who_exists_and_which_switch_includes_them(
    client: TestClient, tmp_path: Path
) -> None:
    walk(client, url_params=signed_link(client, "pilot"))
    walk(client, url_params=signed_link(client, "simulated"))
    db, runtime = _db_and_runtime(client)
    report = write_export(db, runtime, tmp_path / "out")
    note = report.analysis_note
    assert note.startswith("No rankings match the selection")
    assert "1 pilot participant, completed (1 with rankings): --include-pilots" in note
    assert "1 simulated participant, completed (1 with rankings): --include-simulated" in note
    # the bot's spare enrolments (live): in progress, no rankings
    assert note.endswith("2 live participants, in progress (none with rankings): "
                         "--include-incomplete.")  # fmt: skip
    for name in ("analysis.csv", "descriptives.csv"):
        rows = _raw(tmp_path / "out" / name)
        assert rows and {r["selection_note"] for r in rows} == {note}, name
    described = _raw(tmp_path / "out" / "descriptives.csv")
    assert len(described) == 1 and described[0]["n"] == ""


@pytest.mark.parametrize(
    ("value", "expected"),
    [(math.nan, ""), (float("nan"), ""), (1.5, "1.5"), ("None", "'None"), ("NA", "'NA"),
     ("None of these", "None of these"), ("none", "none")],
)  # fmt: skip
def test_missing_is_empty_and_words_read_as_missing_are_escaped(value: Any, expected: str) -> None:
    assert cell(value) == expected


def test_every_word_pandas_reads_as_missing_is_escaped() -> None:
    words = sorted(STR_NA_VALUES - {""})
    assert set(words) <= MISSING_WORDS
    frame = pd.read_csv(io.StringIO("x\n" + "\n".join(cell(w) for w in words) + "\n"))
    assert frame["x"].notna().all()


def test_the_default_study_offers_no_option_read_as_missing() -> None:
    definition = load_definition(None)
    options = [o for q in definition.questions + definition.demographics for o in q.options]
    assert "No experience" in options
    assert not set(options) & (MISSING_WORDS | set(TRAPS))


def test_the_readmes_pandas_snippet_reads_the_files_as_written(export: Path) -> None:
    docs = REPO_ROOT / "docs" / "exports.md"
    readme = docs.read_text(encoding="utf-8")
    section = readme[readme.index("## Reading the files without traps") :]
    code = section[section.index("```python\n") + len("```python\n") :]
    code = code[: code.index("```")]
    assert "keep_default_na=False" in code and 'na = ""' in section
    names: dict[str, Any] = {}
    exec(code.replace("DIR", str(export)), names)  # the snippet as a reader runs it
    people, responses = names["people"], names["responses"]
    assert people["age"].dropna().tolist() == [18]
    assert people["age_declined"].dropna().tolist() == [False, True, True]
    assert "'None" in set(people["more_legible"])  # the participant's word, not a gap
    assert responses["rank_1"].notna().all() and not responses["correct"].isna().any()
