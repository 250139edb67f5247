"""Event kinds come from app.vocabulary.EventKind: no module of app/ logs, builds or compares an
event by a string of its own (read from the syntax tree of every module). The REST API's spelled
out choices are the vocabulary's."""

from __future__ import annotations

import ast
from pathlib import Path
from typing import get_args

import pytest

from app.schemas import ControlRequest
from app.vocabulary import EventKind, StudyState

ROOT = Path(__file__).resolve().parents[1]
KIND_VALUES = frozenset(EventKind)


def _callee(call: ast.Call) -> str:
    func = call.func
    return func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")


def _logs_events(call: ast.Call) -> bool:
    """Event(...), crud.add_event(s)(...), EventRecord(...), on_viewer_event(...), _log(...)."""
    name = _callee(call)
    return "event" in name.lower() or name == "_log"


def _strings(node: ast.AST) -> list[str]:
    """The string literals of an expression (tuples, lists and sets included)."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return [node.value]
    if isinstance(node, ast.Tuple | ast.List | ast.Set):
        return [s for element in node.elts for s in _strings(element)]
    return []


def _is_event_kind(node: ast.AST) -> bool:
    """`Event.kind`, `event.kind`, `self.event.kind`: an event's kind attribute."""
    if not (isinstance(node, ast.Attribute) and node.attr == "kind"):
        return False
    owner = node.value
    name = owner.attr if isinstance(owner, ast.Attribute) else getattr(owner, "id", "")
    return "event" in name.lower()


def free_event_kinds(source: str) -> list[tuple[int, str]]:
    """(line, literal) of every string used as an event kind in the module's source."""
    found: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Call) and _logs_events(node):
            found += [
                (node.lineno, s)
                for keyword in node.keywords
                if keyword.arg == "kind"
                for s in _strings(keyword.value)
            ]
            found += [(node.lineno, s) for arg in node.args for s in _strings(arg)]
            found += [
                (node.lineno, s)
                for arg in [*node.args, *(keyword.value for keyword in node.keywords)]
                for inner in ast.walk(arg)
                if inner is not arg
                for s in _strings(inner)
                if s in KIND_VALUES
            ]
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
            if node.func.attr in ("in_", "not_in") and _is_event_kind(node.func.value):
                found += [(node.lineno, s) for arg in node.args for s in _strings(arg)]
        if isinstance(node, ast.Compare):
            sides = [node.left, *node.comparators]
            if any(_is_event_kind(side) for side in sides):
                found += [(node.lineno, s) for side in sides for s in _strings(side)]
        elif isinstance(node, ast.Dict):
            found += [
                (node.lineno, value.value)
                for key, value in zip(node.keys, node.values, strict=True)
                if isinstance(key, ast.Constant) and key.value == "kind"
                if isinstance(value, ast.Constant) and value.value in KIND_VALUES
            ]
    return sorted(set(found))


PLANTED = [
    'session.add(Event(participant_id=1, kind="excluded"))',
    'crud.add_event(session, participant_id=1, kind="a_new_kind")',
    'crud.add_events(session, events=[(1, "playback_interrupted", {})])',
    'select(Event).where(Event.kind == "camera_changed")',
    'select(Event).where(Event.kind != "object_clicked")',
    'ok = [event for event in events if event.kind in ("enrolled", "declined")]',
    'select(Event).where(Event.kind.not_in(["camera_changed"]))',
    'self._log(token, "object_clicked", {"object": 3})',
    'self._on_viewer_event(token, "viewer_attached", client_id)',
    'rows.append({"participant_id": 1, "kind": "playback_ended", "detail": {}})',
]


@pytest.mark.parametrize("source", PLANTED)
def test_the_scan_finds_a_planted_free_string(source: str) -> None:
    assert free_event_kinds(source)


def test_the_scan_passes_kinds_from_the_vocabulary() -> None:
    source = "\n".join(
        [
            "session.add(Event(participant_id=1, kind=EventKind.EXCLUDED))",
            "crud.add_event(session, participant_id=1, kind=EventKind.ENROLLED, detail={'a': 'b'})",
            "select(Event).where(Event.kind == EventKind.CAMERA_CHANGED)",
            "self._log(token, EventKind.OBJECT_CLICKED, {'label': 'red cube'})",
            "ok = participant.kind == 'simulated' and answer.kind == 'check'",
            "row = {'kind': participant.kind, 'status': 'completed'}",
        ]
    )
    assert free_event_kinds(source) == []


def test_no_module_of_the_app_names_an_event_kind_by_a_free_string() -> None:
    found = {
        str(path.relative_to(ROOT)): hits
        for path in sorted((ROOT / "app").rglob("*.py"))
        if (hits := free_event_kinds(path.read_text(encoding="utf-8")))
    }
    assert found == {}


def test_the_apis_study_states_are_the_vocabularys() -> None:
    # Written out in the schema so that the OpenAPI document keeps an inline enum.
    assert get_args(ControlRequest.model_fields["state"].annotation) == tuple(StudyState)
