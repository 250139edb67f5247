"""JSON Schemas (draft 2020-12) of the export's data.json and study.json, written beside them
(data.schema.json, study.schema.json) and named by the codebook.

data.json's participant objects have the participants.csv columns of this export (with JSON
types: null where the CSV cell is empty) and their answers and trials; study.json's definition
is described from the definition's own dataclasses, so the schema follows the code.
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from app.experimenter.columns import Column
from app.study.definition import StudyDefinition

DATA_SCHEMA = "data.schema.json"
STUDY_SCHEMA = "study.schema.json"
DRAFT = "https://json-schema.org/draft/2020-12/schema"
URL_PREFIX = "url_"

_TIME = {"type": "string", "format": "date-time"}
_COLUMN_TYPES: dict[str, dict[str, Any]] = {
    "string": {"type": "string"},
    "integer": {"type": "integer"},
    "number": {"type": "number"},
    "boolean": {"type": "boolean"},
    "time": _TIME,
    "json": {"type": "object"},
}


def _nullable(schema: dict[str, Any]) -> dict[str, Any]:
    return {"anyOf": [schema, {"type": "null"}]}


def column_schema(column: Column) -> dict[str, Any]:
    """A participants.csv column as a data.json property (null where the cell is empty)."""
    schema = dict(_COLUMN_TYPES.get(column.type, {}))
    return {**_nullable(schema), "description": column.description}


def _object(properties: dict[str, Any], *, closed: bool = True) -> dict[str, Any]:
    return {
        "type": "object",
        "properties": properties,
        "required": list(properties),
        "additionalProperties": not closed,
    }


def data_schema(participant_columns: Sequence[Column]) -> dict[str, Any]:
    """The schema of this export's data.json."""
    integer, number = {"type": "integer"}, {"type": "number"}
    play = _object({
        "section": integer,
        "requested_at": _nullable(_TIME),
        "started_at": _nullable(_TIME),
        "ended_at": _nullable(_TIME),
    })  # fmt: skip
    ranking = _object({
        "section": integer,
        "ranking": {"type": "array", "items": integer,
                    "description": "Object ids, rank 1 first"},
        "submitted_at": _TIME,
        "response_ms": _nullable(integer),
        "client_response_ms": _nullable(integer),
    })  # fmt: skip
    trial = _object({
        "trial_index": integer,
        "is_practice": {"type": "boolean"},
        "block": {"type": "string"},
        "target_id": integer,
        "planner": {"type": "string"},
        "plays": {"type": "array", "items": play},
        "rankings": {"type": "array", "items": ranking},
    })  # fmt: skip
    answer = _object({
        "step": integer,
        "kind": {"type": "string"},
        "item": _nullable({"type": "string"}),
        "value": {"description": "The answer as stored: an object of item id -> answer for "
                  "question and demographics pages (numbers as numbers, choices as their "
                  "labels, 'Prefer not to say' as it is)"},
        "submitted_at": _TIME,
        "response_ms": _nullable(number),
    })  # fmt: skip
    person = _object(
        {c.name: column_schema(c) for c in participant_columns}
        | {
            "answers": {"type": "array", "items": answer},
            "trials": {"type": "array", "items": trial},
        }
    )
    # A link parameter is there only for the participants who came with it.
    person["required"] = [n for n in person["required"] if not n.startswith(URL_PREFIX)]
    return {
        "$schema": DRAFT,
        "title": "data.json: every participant, nested (answers, trials, plays, rankings)",
        **_object({
            "study_hash": {"type": "string", "description": "SHA-256 of the definition"},
            "participants": {"type": "array", "items": person},
        }),
    }  # fmt: skip


def type_schema(hint: Any) -> dict[str, Any]:
    """A JSON Schema for a definition field's type (dataclasses, tuples, unions, scalars)."""
    origin = typing.get_origin(hint)
    if origin in (types.UnionType, typing.Union):
        return {"anyOf": [type_schema(arg) for arg in typing.get_args(hint)]}
    if hint is type(None):
        return {"type": "null"}
    if origin is tuple:
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return {"type": "array", "items": type_schema(args[0])}
        return {"type": "array", "prefixItems": [type_schema(a) for a in args],
                "minItems": len(args), "maxItems": len(args)}  # fmt: skip
    if origin in (list, Sequence):
        (arg,) = typing.get_args(hint) or (Any,)
        return {"type": "array", "items": type_schema(arg)}
    if origin is dict or hint is dict:
        return {"type": "object"}
    if dataclasses.is_dataclass(hint) and isinstance(hint, type):
        return dataclass_schema(hint)
    scalar = {bool: "boolean", int: "integer", float: "number", str: "string"}.get(hint)
    return {"type": scalar} if scalar else {}


def dataclass_schema(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    fields = {f.name: type_schema(hints[f.name]) for f in dataclasses.fields(cls)}
    return {"title": cls.__name__, **_object(fields)}


def study_schema() -> dict[str, Any]:
    """The schema of study.json."""
    number = {"type": "number"}
    obj = _object({
        "id": {"type": "integer"},
        "label": {"type": "string"},
        "name": {"type": "string"},
        "shape": {"type": "string"},
        "color": {"type": "string"},
        "position": {"type": "array", "items": number, "minItems": 3, "maxItems": 3,
                     "description": "x, y, z in metres, robot base frame"},
    }, closed=False)  # fmt: skip
    layout = _object({
        "name": {"type": "string"},
        "description": {"type": "string"},
        "xi": number,
        "frame": {"type": "string"},
        "objects": {"type": "array", "items": obj},
    }, closed=False)  # fmt: skip
    return {
        "$schema": DRAFT,
        "title": "study.json: the definition, its hash, every layout, the app's version",
        **_object({
            "app_version": {"type": "string"},
            "study_hash": {"type": "string"},
            "definition": dataclass_schema(StudyDefinition),
            "xi_variant": {"type": "string"},
            "layouts": {"type": "object", "additionalProperties": layout,
                        "description": "Block name -> its layout"},
        }, closed=False),
    }  # fmt: skip


def json_fields() -> dict[str, tuple[Column, ...]]:
    """The codebook's rows for the JSON files: their top-level fields, naming the schemas."""
    by = f"; JSON Schema: {DATA_SCHEMA}"
    study = f"; JSON Schema: {STUDY_SCHEMA}"
    return {
        "data.json": (
            Column("study_hash", "string", "SHA-256 of the study definition" + by),
            Column("participants", "json", "Every participant: the participants.csv columns "
                   "(null for an empty cell) with answers and trials (plays, rankings)" + by),
        ),
        "study.json": (
            Column("app_version", "string", "The app's version" + study),
            Column("study_hash", "string", "SHA-256 of the definition" + study),
            Column("definition", "json", "The study definition as loaded" + study),
            Column("xi_variant", "string", "Which clutteredness formula xi is" + study),
            Column("layouts", "json", "Block -> layout: name, xi, frame, objects and their "
                   "positions" + study),
        ),
    }  # fmt: skip


def write_schemas(folder: Path, participant_columns: Sequence[Column]) -> None:
    for name, schema in ((DATA_SCHEMA, data_schema(participant_columns)),
                         (STUDY_SCHEMA, study_schema())):  # fmt: skip
        (folder / name).write_text(json.dumps(schema, indent=2) + "\n", encoding="utf-8")
