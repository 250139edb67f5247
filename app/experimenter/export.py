"""Write the study's data to a folder: responses.csv, participants.csv, events.csv, data.json,
codebook.csv, study.json (and the analysis, see `write_analysis`).

Every participant is written, each row flagged (pilot, simulated, excluded, practice): the
analysis, not the export, leaves people out. Times are ISO 8601 in UTC with Z; CSV is UTF-8
with a header; text cells that a spreadsheet would run as a formula are escaped. Memory stays
bounded: participants are read and written a batch at a time.
"""

from __future__ import annotations

import json
import secrets
import shutil
import tempfile
import zipfile
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from app import crud
from app.core.db import Database
from app.experimenter import columns
from app.experimenter.analysis import Selection
from app.experimenter.columns import Column
from app.experimenter.csvfile import CsvFile, text_cell
from app.experimenter.dataset import (
    ParticipantData,
    StudyFacts,
    event_rows,
    iso,
    participant_batches,
    participant_row,
    response_rows,
    url_param_names,
    whole_number,
)
from app.experimenter.preview import STUDY_XI_VARIANT
from app.experimenter.schemas import DATA_SCHEMA, STUDY_SCHEMA, json_fields, write_schemas
from app.experimenter.tables import Tables, write_tables
from app.models import StudyControl
from app.study.definition import PREFER_NOT_TO_SAY
from app.study.runtime import StudyRuntime
from app.vocabulary import StepKind

APP_VERSION = "0.1.0"
EXPORT_KEY_BYTES = 32
FILES = ("responses.csv", "participants.csv", "events.csv", "data.json", "codebook.csv",
         "study.json", DATA_SCHEMA, STUDY_SCHEMA, "analysis.csv", "descriptives.csv",
         "figures/")  # fmt: skip
# What the analysis reads back from the export's CSV files (bounded memory: not every column).
ANALYSIS_READS = {
    "responses.csv": (
        "participant_id",
        "is_practice",
        "block",
        "layout",
        "planner",
        "section",
        "target_id",
        "target",
        "rank_distance_score",
        "correct",
    ),
    "participants.csv": ("participant_id", "kind", "status", "excluded"),
}


class ExportRefused(ValueError):
    """The export cannot be written as asked (the message says why)."""


@dataclass(frozen=True)
class ExportReport:
    folder: Path
    participants: int
    rows: dict[str, int] = field(default_factory=dict)  # data rows per file
    analysis_note: str = ""  # who exists, when the selection matched no rankings


def _json_value(value: Any) -> Any:
    if isinstance(value, datetime):
        return iso(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


def export_key(session: Session) -> bytes:
    """The study's key for hashing external ids (made once, kept with the study control)."""
    control = session.get(StudyControl, 1, with_for_update=True)
    if control is None:
        control = StudyControl(id=1)
        session.add(control)
    if not control.export_key:
        control.export_key = secrets.token_hex(EXPORT_KEY_BYTES)
    return bytes.fromhex(control.export_key)


def participant_columns(
    facts: StudyFacts, url_names: Iterable[str], seen: Seen | None = None
) -> tuple[Column, ...]:
    """participants.csv's columns: the fixed ones, one per question (and <id>_text, and
    <id>_declined after a number of the demographics), one per link parameter; a choice's
    allowed values are its options (and "Prefer not to say" on the demographics page), with any
    other value the data hold (answers stored under an earlier version of the study)."""
    every = facts.definition.questions + facts.definition.demographics
    demographics = {q.id for q in facts.definition.demographics}
    questions = {q.id: q for q in every}
    texts = {q.text_id: q for q in every if q.text_id}
    declined = {column: item for item, column in facts.declined_columns.items()}
    items = {column: item for item, column in facts.answer_columns.items()}

    def answer_column(name: str) -> Column:
        if name in declined:
            return Column(
                name,
                "boolean",
                f"{declined[name]!r} was declined ({PREFER_NOT_TO_SAY!r}; the number column is "
                "then empty); empty when the page was not answered",
                allowed="true|false",
            )
        item = items[name]
        if item in texts:
            question = texts[item]
            return Column(
                name,
                "string",
                f"The words given with {question.other_option!r} of {question.id!r} (empty "
                "when another option was chosen or nothing was written)",
            )
        question = questions[item]
        offered = (PREFER_NOT_TO_SAY,) if item in demographics else ()
        if question.kind == "number":
            return Column(name, "number", f"Answer to {item!r}: {question.prompt} (empty when "
                          "not answered or declined)")  # fmt: skip
        if question.kind == "choice":
            values = (*question.options, *offered)
            return Column(
                name,
                "string",
                f"Answer to {item!r}: {question.prompt} (the option's label; empty when not "
                "answered)",
                allowed=allowed_values(values, seen.of("participants.csv", name) if seen else ()),
            )
        said = f" or {PREFER_NOT_TO_SAY!r}" if offered else ""
        return Column(name, "string", f"Answer to {item!r}: {question.prompt} (the words "
                      f"given{said}; empty when not answered)")  # fmt: skip

    answer_columns = tuple(answer_column(name) for name in facts.answer_header)
    hashed = " (keyed hash unless exported with external ids)"
    url_columns = tuple(
        Column(
            f"url_{name}",
            "string",
            f"The study link's parameter {name}" + (hashed if name in facts.private_params else ""),
        )
        for name in url_names
    )
    return columns.PARTICIPANT_COLUMNS + answer_columns + url_columns


def allowed_values(declared: Iterable[str], seen: Iterable[str] = ()) -> str:
    """A codebook's allowed values: the declared ones in order, then any other the data hold,
    each as the CSV writes it, joined by |."""
    out: list[str] = []
    for value in (*declared, *sorted(seen)):
        text = text_cell(str(value))
        if text and text not in out:
            out.append(text)
    return "|".join(out)


class Seen:
    """The distinct values of a few columns (those with allowed values from the study) as the
    export writes them, so the codebook names every value the files hold."""

    def __init__(self, watched: dict[str, Iterable[str]]) -> None:
        self._values: dict[tuple[str, str], set[str]] = {
            (file, column): set() for file, names in watched.items() for column in names
        }
        self._by_file: dict[str, tuple[str, ...]] = {f: tuple(n) for f, n in watched.items()}

    def add(self, file: str, row: dict[str, Any]) -> None:
        for column in self._by_file.get(file, ()):
            value = row.get(column)
            if value is not None and value != "":
                self._values[(file, column)].add(str(value))

    def of(self, file: str, column: str) -> set[str]:
        return self._values.get((file, column), set())


def response_domains(runtime: StudyRuntime, ranking_size: int) -> dict[str, tuple[str, ...]]:
    """responses.csv's columns whose values the study names: blocks, layouts, planners and the
    objects' labels (target, rank_<k>)."""
    definition = runtime.definition
    labels: list[str] = []
    for layout in runtime.layouts.values():
        labels += [obj.label for obj in layout.objects if obj.label not in labels]
    domains = {
        "block": tuple(b.name for b in definition.blocks),
        "layout": tuple(layout.name for layout in runtime.layouts.values()),
        "planner": tuple(definition.planners),
        "target": tuple(labels),
    }
    return domains | {f"rank_{k}": tuple(labels) for k in range(1, ranking_size + 1)}


def response_codebook(
    runtime: StudyRuntime, ranking_size: int, seen: Seen | None = None
) -> tuple[Column, ...]:
    """responses.csv's columns with the study's values of blocks, planners and labels."""
    domains = response_domains(runtime, ranking_size)
    return tuple(
        replace(c, allowed=allowed_values(
            domains[c.name], seen.of("responses.csv", c.name) if seen else ()
        )) if c.name in domains else c
        for c in columns.response_columns(ranking_size)
    )  # fmt: skip


def study_document(runtime: StudyRuntime, facts: StudyFacts) -> dict[str, Any]:
    """study.json: the definition, its hash, every layout with object positions, the version."""
    return {
        "app_version": APP_VERSION,
        "study_hash": runtime.definition.hash,
        "definition": asdict(runtime.definition),
        "xi_variant": STUDY_XI_VARIANT,
        "layouts": {
            block: {
                "name": layout.name,
                "description": layout.description,
                "xi": facts.xi[block],
                "frame": "robot base frame, metres (z up)",
                "objects": [
                    {
                        "id": obj.id,
                        "label": obj.label,
                        "name": obj.name,
                        "shape": obj.shape,
                        "color": obj.color,
                        "position": [float(v) for v in obj.position],
                    }
                    for obj in layout.objects
                ],
            }
            for block, layout in runtime.layouts.items()
        },
    }


def _answer_value(facts: StudyFacts, kind: str, value: Any) -> Any:
    """A stored answer as data.json holds it: numbers of number items as 18, not 18.0."""
    if kind in (StepKind.QUESTION, StepKind.DEMOGRAPHICS) and isinstance(value, dict):
        return {
            item: whole_number(v) if item in facts.number_items else v for item, v in value.items()
        }
    return value


def _participant_document(
    facts: StudyFacts, data: ParticipantData, answers: Sequence[Any], row: dict[str, Any]
) -> dict[str, Any]:
    return {
        **row,
        "answers": [
            {"step": a.step_index, "kind": a.kind, "item": a.item,
             "value": _answer_value(facts, a.kind, a.value),
             "submitted_at": a.submitted_at, "response_ms": a.response_time_ms}
            for a in answers
        ],
        "trials": [
            {
                "trial_index": t.position, "is_practice": t.is_practice, "block": t.block,
                "target_id": t.target_id, "planner": t.planner,
                "plays": [
                    {"section": p.section, "requested_at": p.requested_at,
                     "started_at": p.started_at, "ended_at": p.ended_at}
                    for p in t.plays
                ],
                "rankings": [
                    {"section": r.section, "ranking": list(r.ranking),
                     "submitted_at": r.submitted_at, "response_ms": r.response_time_ms,
                     "client_response_ms": r.client_response_time_ms}
                    for r in t.rankings
                ],
            }
            for t in data.trials
        ],
    }  # fmt: skip


def write_export(
    db: Database,
    runtime: StudyRuntime,
    folder: Path,
    *,
    with_external_ids: bool = False,
    required_external_param: str | None = None,
    progress: Callable[[int], None] | None = None,
    selection: Selection | None = None,
) -> ExportReport:
    """Write every export file into `folder` (which must be empty or not exist); `selection`
    chooses whose rankings analysis.csv, descriptives.csv and the figures analyse (the data
    files hold everybody)."""
    folder = Path(folder)
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise ExportRefused(f"{folder} exists and is not an empty folder; choose a new one")
    folder.mkdir(parents=True, exist_ok=True)
    facts = StudyFacts(runtime, required_external_param=required_external_param)
    size = facts.ranking_size

    def ensure_key() -> bytes:
        with db.write() as session:
            return export_key(session)

    key = None if with_external_ids else db.call(ensure_key)  # SQLite: on the requests' thread
    with db.read() as session:
        url_names = url_param_names(session)
        people = participant_columns(facts, url_names)
        headers = {
            "responses.csv": columns.response_columns(size),
            "participants.csv": people,
            "events.csv": columns.EVENT_COLUMNS,
        }
        seen = Seen({
            "responses.csv": response_domains(runtime, size),
            "participants.csv": [c.name for c in people if c.allowed],
        })  # fmt: skip
        files = {
            name: CsvFile(folder / name, [c.name for c in cols]) for name, cols in headers.items()
        }
        n = 0
        with (folder / "data.json").open("w", encoding="utf-8") as data:
            data.write('{"study_hash": ' + json.dumps(runtime.definition.hash))
            data.write(', "participants": [\n')
            first = True
            for batch in participant_batches(session):
                ids = [d.participant.id for d in batch]
                answers = crud.answers_of(session, participant_ids=ids)
                for loaded in batch:
                    participant = loaded.participant
                    for row in response_rows(facts, loaded):
                        files["responses.csv"].write(row)
                        seen.add("responses.csv", row)
                    person = participant_row(
                        facts, participant, answers[participant.id], external_key=key
                    )
                    files["participants.csv"].write(person)
                    seen.add("participants.csv", person)
                    document = _participant_document(facts, loaded, answers[participant.id], person)
                    data.write(
                        ("" if first else ",\n")
                        + json.dumps(document, default=_json_value, ensure_ascii=False)
                    )
                    first = False
                for event in event_rows(session, ids):
                    files["events.csv"].write(event)
                n += len(batch)
                if progress is not None:
                    progress(n)
            data.write("\n]}\n")
    for file in files.values():
        file.close()
    people = participant_columns(facts, url_names, seen)  # with the values the data hold
    codebook = write_codebook(
        folder,
        {
            "responses.csv": response_codebook(runtime, size, seen),
            "participants.csv": people,
            "events.csv": columns.EVENT_COLUMNS,
            "analysis.csv": columns.ANALYSIS_COLUMNS + columns.SELECTION_COLUMNS,
            "descriptives.csv": columns.descriptive_columns(size),
        },
    )
    study = study_document(runtime, facts)
    (folder / "study.json").write_text(
        json.dumps(study, indent=2, ensure_ascii=False, default=_json_value), encoding="utf-8"
    )
    write_schemas(folder, people)
    rows = {name: f.rows for name, f in files.items()} | {"codebook.csv": codebook}
    tables = write_analysis(folder, runtime, size, selection or Selection())
    rows |= tables.rows
    return ExportReport(folder=folder, participants=n, rows=rows, analysis_note=tables.note)


def write_codebook(folder: Path, files: dict[str, Sequence[Column]]) -> int:
    """codebook.csv: a row per column of each CSV file, then a row per top-level field of
    data.json and study.json naming their JSON Schema files; returns its number of rows."""
    book = CsvFile(folder / "codebook.csv", [c.name for c in columns.CODEBOOK_COLUMNS])
    for name, cols in files.items():
        for c in cols:
            book.write({"file": name, **asdict(c)})
    for name, fields in json_fields().items():
        for c in fields:
            book.write({"file": name, **asdict(c)})
    book.close()
    return book.rows


def write_analysis(
    folder: Path, runtime: StudyRuntime, ranking_size: int, selection: Selection | None = None
) -> Tables:
    """analysis.csv, descriptives.csv and figures/ from the exported responses, of the
    selection's participants (by default, as the dashboard's: live, completed, not excluded)."""
    import pandas as pd

    from app.experimenter.figures import write_figures
    from app.experimenter.report import analyse_study

    balanced = tuple(f"balanced_distance_{k}" for k in range(1, ranking_size + 1))
    responses = pd.read_csv(
        folder / "responses.csv",
        usecols=[*ANALYSIS_READS["responses.csv"], *balanced],
        dtype={"participant_id": str, "block": str, "planner": str, "layout": str},
        keep_default_na=False,
        na_values=[""],
    )
    participants = pd.read_csv(
        folder / "participants.csv",
        usecols=list(ANALYSIS_READS["participants.csv"]),
        dtype=str,
        keep_default_na=False,
    )
    result = analyse_study(responses, participants, runtime.definition, selection)
    tables = write_tables(folder, result, responses, participants, ranking_size=ranking_size)
    write_figures(result, folder / "figures")
    return tables


def zip_folder(folder: Path, target: Path) -> Path:
    """The folder's files as one zip (deflated), written to `target` file by file."""
    with zipfile.ZipFile(target, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                archive.write(path, path.relative_to(folder).as_posix())
    return target


def export_zip(
    db: Database,
    runtime: StudyRuntime,
    *,
    with_external_ids: bool = False,
    required_external_param: str | None = None,
    selection: Selection | None = None,
) -> Path:
    """The whole export as study-export.zip in a new temporary folder (the caller removes the
    folder, e.g. once the file is sent)."""
    scratch = Path(tempfile.mkdtemp(prefix="study-export-"))
    try:
        write_export(
            db,
            runtime,
            scratch / "export",
            with_external_ids=with_external_ids,
            required_external_param=required_external_param,
            selection=selection,
        )
        archive = zip_folder(scratch / "export", scratch / "study-export.zip")
        shutil.rmtree(scratch / "export")
        return archive
    except BaseException:
        shutil.rmtree(scratch, ignore_errors=True)
        raise
