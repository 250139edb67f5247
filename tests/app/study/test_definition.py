"""Study definition: the default study, a worked custom study, every validation error, answers."""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import re
import shutil
import tomllib
from pathlib import Path
from typing import Any

import pytest

from app.study.answers import validate_answer
from app.study.definition import (
    DEFAULT_DEFINITION_PATH,
    PREFER_NOT_TO_SAY,
    BlockDef,
    CompletionDef,
    PracticeDef,
    QuestionDef,
    StudyDefinition,
    ViewerDef,
)
from app.study.definition_loader import load_definition
from app.viewer.camera import Camera
from planners import load_layout

DELETE = object()  # marks a key to remove in a mutation

FOUR_CUBES = {
    "name": "four-cubes",
    "description": "Four cubes in a square, for a custom study.",
    "frame": "base",
    "objects": [
        {
            "id": 1,
            "label": "A",
            "shape": "cube",
            "color": "#D62728",
            "position": [0.5, -0.3, -0.15],
        },
        {
            "id": 2,
            "label": "B",
            "shape": "cube",
            "color": "#1F77B4",
            "position": [0.5, -0.5, -0.15],
        },
        {
            "id": 3,
            "label": "C",
            "shape": "cube",
            "color": "#2CA02C",
            "position": [0.7, -0.3, -0.15],
        },
        {
            "id": 4,
            "label": "D",
            "shape": "cube",
            "color": "#FF7F0E",
            "position": [0.7, -0.5, -0.15],
        },
    ],
}

# The worked custom study, written as a researcher would (comments, tables, multi-line text).
CUSTOM_TOML = '''
# A small study: four cubes next to the published row.
[study]
name = "custom"
title = "Custom study"
planners = ["straight_line", "bodden"]
sections = 2
rank_after_sections = [1]
ranking_size = 3
block_order = "fixed"

[[blocks]]
name = "cubes"
layout = "four_cubes.json"   # next to this file

[[blocks]]
name = "row"
layout = "uncluttered-row"
targets = [2, 4]

[practice]
block = "cubes"
target = 4
planner = "straight_line"

[viewer]
camera_position = [2, 0, 1.5]
camera_look_at = [0.5, -0.4, 0.9]
allow_camera_control = true
min_screen_width = 800
min_screen_height = 500

[consent]
text = """
First paragraph.

Second paragraph.
"""
agree_label = "Yes"
decline_label = "No"

[instructions]
text = "Watch and rank."

[[questions]]
id = "why"
kind = "text"
prompt = "Why?"
required = false
max_length = 10

[[questions]]
id = "score"
kind = "number"
prompt = "Score"
min = 0
max = 10

[[questions]]
id = "pick"
kind = "choice"
prompt = "Pick one"
options = ["a", "b"]

[[demographics]]
id = "age"
kind = "number"
prompt = "Age"
min = 18

[completion]
code = "ABC-1"
redirect_url = "https://example.org/done?cc={code}"
decline_code = "NO_1"
'''

# The same study as data, for the mutations of the error cases.
CUSTOM: dict[str, Any] = {
    "study": {
        "name": "custom",
        "title": "Custom study",
        "planners": ["straight_line", "bodden"],
        "sections": 2,
        "rank_after_sections": [1],
        "ranking_size": 3,
        "block_order": "fixed",
    },
    "blocks": [
        {"name": "cubes", "layout": "four_cubes.json"},
        {"name": "row", "layout": "uncluttered-row", "targets": [2, 4]},
    ],
    "practice": {"block": "cubes", "target": 4, "planner": "straight_line"},
    "viewer": {
        "camera_position": [2, 0, 1.5],
        "camera_look_at": [0.5, -0.4, 0.9],
        "allow_camera_control": True,
        "min_screen_width": 800,
        "min_screen_height": 500,
    },
    "consent": {
        "text": "First paragraph.\n\nSecond paragraph.\n",
        "agree_label": "Yes",
        "decline_label": "No",
    },
    "instructions": {"text": "Watch and rank."},
    "questions": [
        {"id": "why", "kind": "text", "prompt": "Why?", "required": False, "max_length": 10},
        {"id": "score", "kind": "number", "prompt": "Score", "min": 0, "max": 10},
        {"id": "pick", "kind": "choice", "prompt": "Pick one", "options": ["a", "b"]},
    ],
    "demographics": [{"id": "age", "kind": "number", "prompt": "Age", "min": 18}],
    "completion": {
        "code": "ABC-1",
        "redirect_url": "https://example.org/done?cc={code}",
        "decline_code": "NO_1",
    },
}


def toml_value(value: Any) -> str:
    """One TOML value on one line (inline tables and arrays), whatever the type."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)  # also right for TOML's inf, -inf and nan
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a TOML basic string
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        items = (f"{json.dumps(k)} = {toml_value(v)}" for k, v in sorted(value.items()))
        return "{" + ", ".join(items) + "}"
    raise TypeError(value)


def toml_document(doc: dict[str, Any]) -> str:
    """``doc`` as TOML in a style unlike the hand-written files: sorted keys, inline tables."""
    return "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in sorted(doc.items()))


def mutate(doc: dict[str, Any], path: str, value: Any) -> None:
    """Set (or with DELETE remove) ``path`` like "blocks[1].targets" in ``doc``."""
    tokens: list[str | int] = [
        int(t[1:-1]) if t.startswith("[") else t for t in re.findall(r"\[\d+\]|[^.\[\]]+", path)
    ]
    node: Any = doc
    for token in tokens[:-1]:
        node = node[token]
    if value is DELETE:
        del node[tokens[-1]]
    else:
        node[tokens[-1]] = value


@pytest.fixture
def study_dir(tmp_path: Path) -> Path:
    folder = tmp_path / "study"
    folder.mkdir()
    (folder / "four_cubes.json").write_text(json.dumps(FOUR_CUBES, indent=2))
    (folder / "broken.json").write_text(json.dumps({"name": "broken", "frame": "base"}))
    return folder


def write(folder: Path, doc: dict[str, Any], name: str = "study.toml") -> Path:
    path = folder / name
    path.write_text(toml_document(doc))
    return path


def without_source(definition: StudyDefinition) -> StudyDefinition:
    return dataclasses.replace(definition, source="")


# -- the default study --------------------------------------------------------------------------


def test_default_study_is_the_papers() -> None:
    study = load_definition()
    assert (
        study
        == load_definition(DEFAULT_DEFINITION_PATH)
        == load_definition(str(DEFAULT_DEFINITION_PATH))
    )
    assert study.source == str(DEFAULT_DEFINITION_PATH)
    assert study.n_trials == 31
    assert study.planners == ("potential_field", "bodden")
    assert (study.n_sections, study.rank_after_sections, study.ranking_size) == (3, (1, 2), 5)
    assert study.block_order == "counterbalanced"
    uncluttered = study.block("uncluttered")
    assert (uncluttered.name, uncluttered.layout, uncluttered.targets) == (
        "uncluttered",
        "uncluttered-row",
        (1, 2, 3, 4, 5),
    )
    cluttered = study.block("cluttered")
    assert cluttered.targets == load_layout("cluttered-tools").targets
    assert len(cluttered.targets) == 10
    assert study.layout_names == {"uncluttered": "uncluttered-row", "cluttered": "cluttered-tools"}
    assert study.practice == PracticeDef("uncluttered", 3, "straight_line")
    assert study.viewer == ViewerDef(
        Camera((1.6, -0.45, 1.8), (0.45, -0.45, 0.95)), False, 1000, 600
    )
    for block in study.blocks:  # each block frames its own table (tests/app/viewer/test_cameras.py)
        assert block.camera is not None
        assert study.camera_of(block.name) == block.camera
    assert [q.id for q in study.questions] == ["more_legible"]
    assert study.questions[0].prompt == "What would make the motion of the robot more legible?"
    assert study.questions[0].kind == "text" and study.questions[0].required
    assert [q.id for q in study.demographics] == ["age", "gender", "robot_experience", "handedness"]
    age = study.question("age")
    assert (age.kind, age.min, age.max) == ("number", 18.0, 110.0)
    assert all(q.kind == "choice" and q.options for q in study.demographics[1:])
    assert study.completion.code and study.completion.redirect_url is None
    assert study.completion.decline_redirect_url is None
    assert "30 minutes" in study.consent.text and "voluntary" in study.consent.text
    assert "practice" in study.instructions
    assert re.fullmatch(r"[0-9a-f]{64}", study.hash)


def test_block_and_question_lookups_name_the_problem() -> None:
    study = load_definition()
    with pytest.raises(KeyError, match="unknown block 'nope'; the study's blocks: uncluttered"):
        study.block("nope")
    with pytest.raises(KeyError, match="unknown question id 'nope'"):
        study.question("nope")


# -- the hash -----------------------------------------------------------------------------------


def test_hash_ignores_formatting_comments_and_location(tmp_path: Path) -> None:
    study = load_definition()
    raw = _default_as_data()
    copy_path = write(tmp_path, raw, "reformatted.toml")
    assert "#" not in copy_path.read_text()  # no comments, one line per table
    reformatted = load_definition(copy_path)
    assert without_source(reformatted) == without_source(study)
    assert reformatted.hash == study.hash
    assert load_definition().hash == study.hash


@pytest.mark.parametrize(
    ("path", "value"),
    [
        ("study.ranking_size", 4),
        ("study.block_order", "fixed"),
        ("study.section_cut", "time"),
        ("study.section_timing", "continuous"),
        ("study.section_playback", "from_start"),
        ("study.min_section_duration", 0.5),
        ("blocks[0].section_cut", "arc_length"),
        ("blocks[0].targets", [1, 2, 3, 4]),
        ("consent.text", "Another consent text."),
        ("demographics[0].max", 99),
        ("completion.code", "OTHER"),
    ],
)
def test_hash_changes_with_the_content(tmp_path: Path, path: str, value: Any) -> None:
    raw = _default_as_data()
    mutate(raw, path, value)
    assert load_definition(write(tmp_path, raw)).hash != load_definition().hash


def _default_as_data() -> dict[str, Any]:
    return tomllib.loads(DEFAULT_DEFINITION_PATH.read_text())


# -- a worked custom study ----------------------------------------------------------------------


def test_custom_study_with_its_own_layout(study_dir: Path) -> None:
    path = study_dir / "custom.toml"
    path.write_text(CUSTOM_TOML)
    study = load_definition(path)
    layout_file = str((study_dir / "four_cubes.json").resolve())
    assert study.blocks == (
        BlockDef("cubes", layout_file, (1, 2, 3, 4)),  # default targets: every object
        BlockDef("row", "uncluttered-row", (2, 4)),
    )
    assert load_layout(study.block("cubes").layout).name == "four-cubes"
    assert study.n_trials == 1 + (4 + 2) * 2
    assert (study.n_sections, study.rank_after_sections, study.ranking_size) == (2, (1,), 3)
    assert study.viewer.camera.position == (2.0, 0.0, 1.5)
    assert study.viewer.allow_camera_control is True
    assert study.viewer.antialias == "auto"  # left out: the default
    assert study.consent.text == "First paragraph.\n\nSecond paragraph."
    assert study.questions == (
        QuestionDef("why", "text", "Why?", required=False, max_length=10),
        QuestionDef("score", "number", "Score", min=0.0, max=10.0),
        QuestionDef("pick", "choice", "Pick one", options=("a", "b")),
    )
    assert study.demographics == (QuestionDef("age", "number", "Age", min=18.0),)
    assert study.completion == CompletionDef(
        "ABC-1", "https://example.org/done?cc={code}", "NO_1", None
    )
    # The data form (inline tables, no comments) is the same study, with the same hash.
    same = load_definition(write(study_dir, CUSTOM))
    assert without_source(same) == without_source(study) and same.hash == study.hash
    # Moving the study folder (definition and layout file) keeps the hash.
    moved = study_dir.parent / "moved"
    shutil.copytree(study_dir, moved)
    assert load_definition(moved / "custom.toml").hash == study.hash


def test_a_block_camera_overrides_the_viewers(study_dir: Path) -> None:
    doc = copy.deepcopy(CUSTOM)
    doc["blocks"][1]["viewer"] = {
        "camera_position": [1, -0.4, 1.2],
        "camera_look_at": [0.5, -0.4, 0.8],
    }
    study = load_definition(write(study_dir, doc))
    assert study.block("row").camera == Camera((1.0, -0.4, 1.2), (0.5, -0.4, 0.8))
    assert study.camera_of("row") == Camera((1.0, -0.4, 1.2), (0.5, -0.4, 0.8))
    assert study.block("cubes").camera is None
    assert study.camera_of("cubes") == study.viewer.camera
    plain = load_definition(write(study_dir, CUSTOM, "plain.toml"))
    assert plain.hash != study.hash  # a block camera is content


def test_section_settings_default_to_the_published_study_and_blocks_override_them(
    study_dir: Path,
) -> None:
    study = load_definition(write(study_dir, CUSTOM))
    assert (study.section_cut, study.section_timing) == ("waypoints", "rest_to_rest")
    assert (study.section_playback, study.min_section_duration) == ("continue", 0.75)
    assert study.sectioning_of("row") == ("waypoints", "rest_to_rest")
    assert not study.plays_from_start(1)
    doc = copy.deepcopy(CUSTOM)
    mutate(doc, "study.section_cut", "arc_length")
    mutate(doc, "study.section_playback", "from_start")
    mutate(doc, "study.min_section_duration", 1)
    mutate(doc, "blocks[1].section_timing", "continuous")
    mutate(doc, "blocks[1].section_cut", "time")
    changed = load_definition(write(study_dir, doc, "changed.toml"))
    assert changed.sectioning_of("cubes") == ("arc_length", "rest_to_rest")
    assert changed.sectioning_of("row") == ("time", "continuous")
    assert changed.min_section_duration == 1.0
    # from_start applies to the sections a ranking follows (here 1 of 2), not to the last.
    assert changed.plays_from_start(1) and not changed.plays_from_start(2)
    assert changed.hash != study.hash
    # Writing the defaults out is the same study as leaving them out.
    explicit = copy.deepcopy(CUSTOM)
    for key, value in (
        ("section_cut", "waypoints"),
        ("section_timing", "rest_to_rest"),
        ("section_playback", "continue"),
        ("min_section_duration", 0.75),
    ):
        mutate(explicit, f"study.{key}", value)
    assert load_definition(write(study_dir, explicit, "explicit.toml")).hash == study.hash


def test_practice_and_questions_are_optional(study_dir: Path) -> None:
    doc = copy.deepcopy(CUSTOM)
    for key in ("practice", "questions", "demographics"):
        del doc[key]
    del doc["completion"]["redirect_url"]
    study = load_definition(write(study_dir, doc))
    assert study.practice is None and study.n_trials == 12
    assert study.questions == () and study.demographics == ()
    assert study.completion.redirect_url is None


def test_rank_after_sections_are_sorted(study_dir: Path) -> None:
    doc = copy.deepcopy(CUSTOM)
    mutate(doc, "study.sections", 4)
    mutate(doc, "study.rank_after_sections", [3, 1])
    assert load_definition(write(study_dir, doc)).rank_after_sections == (1, 3)


# -- every validation error ---------------------------------------------------------------------

PLANNER_LIST = "valid planners: 'straight_line', 'potential_field', 'bodden'"

ERRORS: list[tuple[list[tuple[str, Any]], str]] = [
    # top level
    ([("tilte", "x")], "unknown keys ['tilte'] (allowed: blocks, completion, consent,"),
    ([("viewer", DELETE)], "missing keys ['viewer']"),
    # [study]
    ([("study", "x")], "study: must be a table ([study])"),
    (
        [("study.sectons", 3)],
        "study: unknown keys ['sectons'] (allowed: block_order, min_section_duration, name,",
    ),
    (
        [("study.section_cut", "thirds")],
        "study.section_cut: must be one of 'waypoints', 'time', 'arc_length', got 'thirds'",
    ),
    (
        [("study.section_timing", 3)],
        "study.section_timing: must be one of 'rest_to_rest', 'continuous', got 3",
    ),
    (
        [("study.section_playback", "again")],
        "study.section_playback: must be one of 'continue', 'from_start', got 'again'",
    ),
    ([("study.min_section_duration", -1)], "study.min_section_duration: must be 0 or more"),
    ([("study.min_section_duration", "1 s")], "study.min_section_duration: must be a number"),
    (
        [("blocks[0].section_cut", ["time"])],
        "blocks[0].section_cut: must be one of 'waypoints', 'time', 'arc_length', got ['time']",
    ),
    (
        [("blocks[1].section_timing", "smooth")],
        "blocks[1].section_timing: must be one of 'rest_to_rest', 'continuous', got 'smooth'",
    ),
    ([("study.title", DELETE)], "study: missing keys ['title']"),
    ([("study.name", " ")], "study.name: must not be empty"),
    ([("study.name", "my study")], "study.name: 'my study' must start with a letter or digit"),
    ([("study.title", 3)], "study.title: must be a string, got 3"),
    ([("study.planners", "bodden")], "study.planners: must be a list of planner names"),
    ([("study.planners", [])], "study.planners: must name at least one planner"),
    (
        [("study.planners", ["teleport"])],
        f"study.planners: unknown planner 'teleport'; {PLANNER_LIST}",
    ),
    ([("study.planners", ["bodden", "bodden"])], "study.planners: 'bodden' is repeated"),
    ([("study.sections", "three")], "study.sections: must be an integer, got 'three'"),
    ([("study.sections", True)], "study.sections: must be an integer, got True"),
    ([("study.sections", 1)], "study.sections: must be at least 2, got 1"),
    ([("study.rank_after_sections", [2])], "study.rank_after_sections: 2 is not a section in 1..1"),
    ([("study.rank_after_sections", [0])], "study.rank_after_sections: 0 is not a section in 1..1"),
    ([("study.rank_after_sections", [])], "study.rank_after_sections: must name at least one"),
    (
        [("study.sections", 3), ("study.rank_after_sections", [1, 1])],
        "study.rank_after_sections: 1 is repeated",
    ),
    ([("study.rank_after_sections", 1)], "study.rank_after_sections: must be a list of integers"),
    ([("study.ranking_size", 1)], "study.ranking_size: must be at least 2, got 1"),
    ([("study.ranking_size", 3.0)], "study.ranking_size: must be an integer, got 3.0"),
    (
        [("study.ranking_size", 5)],
        "study.ranking_size: 5 is more than the 4 objects of block 'cubes'",
    ),
    (
        [("study.block_order", "latin")],
        "study.block_order: must be one of 'counterbalanced', 'fixed', 'random'",
    ),
    # [[blocks]]
    ([("blocks", [])], "blocks: a study needs at least one block"),
    ([("blocks", "cubes")], "blocks: must be an array of tables ([[blocks]])"),
    ([("blocks[0].colour", "red")], "blocks[0]: unknown keys ['colour'] (allowed: layout, name,"),
    ([("blocks[0].layout", DELETE)], "blocks[0]: missing keys ['layout']"),
    ([("blocks[1].name", "cubes")], "blocks[1].name: 'cubes' is already the name of another block"),
    ([("blocks[0].layout", "nowhere")], "blocks[0].layout: unknown layout 'nowhere'; available:"),
    ([("blocks[0].layout", "missing.json")], "blocks[0].layout: no layout file at /"),
    ([("blocks[0].layout", "broken.json")], "blocks[0].layout: /"),  # + the planners' message
    ([("blocks[0].layout", "")], "blocks[0].layout: must not be empty"),
    (
        [("blocks[1].targets", [2, 21])],
        "blocks[1].targets: 21 is not an object of layout 'uncluttered-row'",
    ),
    ([("blocks[1].targets", [2, 2])], "blocks[1].targets: 2 is repeated"),
    ([("blocks[1].targets", [])], "blocks[1].targets: must list at least one object id"),
    ([("blocks[1].targets", ["2"])], "blocks[1].targets: must be a list of integers"),
    # [practice]
    ([("practice", 3)], "practice: must be a table ([practice])"),
    ([("practice.speed", 1)], "practice: unknown keys ['speed']"),
    ([("practice.planner", DELETE)], "practice: missing keys ['planner']"),
    ([("practice.block", "nope")], "practice.block: 'nope' is not a block; the blocks: cubes, row"),
    ([("practice.block", ["cubes"])], "practice.block: must be a string"),
    (
        [("practice.target", 9)],
        "practice.target: 9 is not an object of the layout of block 'cubes'",
    ),
    ([("practice.target", "4")], "practice.target: must be an integer, got '4'"),
    (
        [("practice.planner", "teleport")],
        f"practice.planner: unknown planner 'teleport'; {PLANNER_LIST}",
    ),
    # [viewer]
    ([("viewer.zoom", 2)], "viewer: unknown keys ['zoom']"),
    # [blocks.viewer]: a block's own camera
    ([("blocks[1].viewer", 3)], "blocks[1].viewer: must be a table"),
    ([("blocks[1].viewer", {"camera_position": [1, 0, 1]})], "blocks[1].viewer: missing keys"),
    (
        [
            (
                "blocks[1].viewer",
                {"camera_position": [1, 0, 1], "camera_look_at": [0, 0, 1], "fov": 1},
            )
        ],
        "blocks[1].viewer: unknown keys ['fov']",
    ),
    (
        [("blocks[1].viewer", {"camera_position": [1, 0], "camera_look_at": [0, 0, 1]})],
        "blocks[1].viewer.camera_position: must be 3 finite numbers",
    ),
    (
        [("blocks[1].viewer", {"camera_position": [1, 0, 1], "camera_look_at": [0, math.nan, 1]})],
        "blocks[1].viewer.camera_look_at: must be 3 finite numbers",
    ),
    (
        [("blocks[0].viewer", {"camera_position": [1, 0, 1], "camera_look_at": [1, 0, 1]})],
        "blocks[0].viewer.camera_look_at: must differ from camera_position",
    ),
    (
        [("viewer.antialias", True)],
        "viewer.antialias: must be one of 'auto', 'always', 'never', got True",
    ),
    ([("viewer.camera_position", [1, 2])], "viewer.camera_position: must be 3 finite numbers"),
    ([("viewer.camera_position", [1, 2, math.inf])], "viewer.camera_position: must be 3 finite"),
    ([("viewer.camera_position", [1, True, 0])], "viewer.camera_position: must be 3 finite"),
    ([("viewer.camera_look_at", ["a", 0, 0])], "viewer.camera_look_at: must be 3 finite numbers"),
    ([("viewer.camera_look_at", [2, 0, 1.5])], "viewer.camera_look_at: must differ from camera_"),
    ([("viewer.allow_camera_control", "no")], "viewer.allow_camera_control: must be true or false"),
    ([("viewer.min_screen_width", 0)], "viewer.min_screen_width: must be at least 1, got 0"),
    ([("viewer.min_screen_height", 500.5)], "viewer.min_screen_height: must be an integer"),
    # [consent], [instructions]
    ([("consent.text", "  \n ")], "consent.text: must not be empty"),
    ([("consent.decline_label", DELETE)], "consent: missing keys ['decline_label']"),
    ([("instructions", "Watch.")], "instructions: must be a table ([instructions])"),
    ([("instructions.text", 5)], "instructions.text: must be a string, got 5"),
    # [[questions]], [[demographics]]
    ([("questions", "why")], "questions: must be an array of tables ([[questions]])"),
    ([("questions[0].prompt", DELETE)], "questions[0]: missing keys ['prompt']"),
    ([("questions[0].prompt", "")], "questions[0].prompt: must not be empty"),
    ([("questions[0].id", "why not")], "questions[0].id: 'why not' must start with a letter"),
    ([("questions[0].id", "pick")], "questions[2].id: 'pick' is used by another item"),
    ([("demographics[0].id", "why")], "demographics[0].id: 'why' is used by another item"),
    (
        [("questions[0].kind", "essay")],
        "questions[0].kind: must be one of 'text', 'number', 'choice'",
    ),
    ([("questions[0].options", ["a", "b"])], "questions[0]: unknown keys ['options'] (allowed:"),
    ([("questions[2].max_length", 9)], "questions[2]: unknown keys ['max_length'] (allowed:"),
    ([("questions[1].max_length", 9)], "questions[1]: unknown keys ['max_length'] (allowed:"),
    ([("questions[0].max_length", 0)], "questions[0].max_length: must be at least 1, got 0"),
    ([("questions[0].required", "yes")], "questions[0].required: must be true or false"),
    ([("questions[1].min", 11)], "questions[1].min: 11 is greater than max 10"),
    ([("questions[1].max", "ten")], "questions[1].max: must be a number, got 'ten'"),
    ([("questions[1].min", math.nan)], "questions[1].min: must be finite, got nan"),
    ([("questions[2].options", DELETE)], "questions[2]: missing keys ['options']"),
    ([("questions[2].options", [])], "questions[2].options: must list at least 2 options"),
    ([("questions[2].options", "a, b")], "questions[2].options: must be a list of strings"),
    ([("questions[2].options", ["a", " "])], "questions[2].options: an option is empty"),
    ([("questions[2].options", ["a", "a"])], "questions[2].options: 'a' is repeated"),
    ([("questions[2].other_text", "yes")], "questions[2].other_text: must be true or false"),
    ([("questions[0].other_text", True)], "questions[0]: unknown keys ['other_text'] (allowed:"),
    (
        [("questions[2].other_text", True), ("questions[0].id", "pick_text")],
        "questions[0].id: 'pick_text' is where another item's other_text answer is stored",
    ),
    (
        [
            (
                "demographics[0]",
                {"id": "x", "kind": "choice", "prompt": "X", "options": ["a", PREFER_NOT_TO_SAY]},
            )
        ],
        "demographics[0].options: 'Prefer not to say' is offered on every demographics item",
    ),
    # [completion]
    ([("completion.extra", 1)], "completion: unknown keys ['extra']"),
    ([("completion.decline_code", DELETE)], "completion: missing keys ['decline_code']"),
    ([("completion.code", "")], "completion.code: must not be empty"),
    ([("completion.code", "A B")], "completion.code: 'A B' must be letters, digits, '-' and '_'"),
    ([("completion.redirect_url", 5)], "completion.redirect_url: must be a string, got 5"),
    (
        [("completion.redirect_url", "ftp://example.org")],
        "completion.redirect_url: 'ftp://example.org' must start with https:// or http://",
    ),
    (
        [("completion.decline_redirect_url", "example.org")],
        "completion.decline_redirect_url: 'example.org' must start with https:// or http://",
    ),
]


@pytest.mark.parametrize(
    ("changes", "message"),
    ERRORS,
    ids=[f"{i}-{changes[0][0]}" for i, (changes, _) in enumerate(ERRORS)],
)
def test_validation_errors_name_file_and_field(
    study_dir: Path, changes: list[tuple[str, Any]], message: str
) -> None:
    doc = copy.deepcopy(CUSTOM)
    for path, value in changes:
        mutate(doc, path, value)
    path = write(study_dir, doc)
    with pytest.raises(ValueError) as caught:
        load_definition(path)
    assert str(caught.value).startswith(f"{path}: {message}"), str(caught.value)


def test_broken_layout_file_reports_the_planners_problem(study_dir: Path) -> None:
    doc = copy.deepcopy(CUSTOM)
    mutate(doc, "blocks[0].layout", "broken.json")
    path = write(study_dir, doc)
    broken = (study_dir / "broken.json").resolve()
    with pytest.raises(ValueError, match=re.escape(f"blocks[0].layout: {broken}: missing keys")):
        load_definition(path)


def test_unreadable_files(tmp_path: Path) -> None:
    missing = tmp_path / "none.toml"
    with pytest.raises(ValueError, match=re.escape(f"{missing}: no study definition file there")):
        load_definition(missing)
    bad = tmp_path / "bad.toml"
    bad.write_text("[study\nname = 1\n")
    with pytest.raises(ValueError, match=re.escape(f"{bad}: not valid TOML")):
        load_definition(bad)


# -- answers ------------------------------------------------------------------------------------

TEXT = QuestionDef("more", "text", "More?", max_length=10)
NUMBER = QuestionDef("age", "number", "Age", min=18, max=110)
CHOICE = QuestionDef("hand", "choice", "Hand", options=("Right", "Left", "Both"))


@pytest.mark.parametrize(
    ("question", "value", "expected"),
    [
        (TEXT, "  smoother  ", "smoother"),
        (TEXT, "x" * 10, "x" * 10),
        (NUMBER, 18, 18.0),
        (NUMBER, "42", 42.0),
        (NUMBER, " 110 ", 110.0),
        (NUMBER, 30.5, 30.5),
        (CHOICE, "Left", "Left"),
        (CHOICE, " Both ", "Both"),
        (dataclasses.replace(TEXT, required=False), "  ", None),
        (dataclasses.replace(NUMBER, required=False), None, None),
        (dataclasses.replace(CHOICE, required=False), "", None),
        (QuestionDef("n", "number", "N"), -1e9, -1e9),  # no bounds
    ],
)
def test_valid_answers_are_normalised(question: QuestionDef, value: Any, expected: Any) -> None:
    assert validate_answer(question, value) == expected


@pytest.mark.parametrize(
    ("question", "value", "message"),
    [
        (TEXT, None, "please answer this question"),
        (TEXT, "   ", "please answer this question"),
        (TEXT, "x" * 11, "please shorten your answer to at most 10 characters (it has 11)"),
        (TEXT, 5, "please answer in words"),
        (NUMBER, "", "please answer this question"),
        (NUMBER, "eighteen", "please enter a number"),
        (NUMBER, True, "please enter a number"),
        (NUMBER, "nan", "please enter a number"),
        (NUMBER, [18], "please enter a number"),
        (NUMBER, 17, "please enter a number between 18 and 110"),
        (NUMBER, "111", "please enter a number between 18 and 110"),
        (QuestionDef("n", "number", "N", min=0), -1, "please enter a number of at least 0"),
        (QuestionDef("n", "number", "N", max=5), 5.5, "please enter a number of at most 5"),
        (CHOICE, "Up", "please choose one of the options"),
        (CHOICE, 1, "please choose one of the options"),
        (CHOICE, None, "please answer this question"),
        (QuestionDef("q", "essay", "Q"), "x", "unknown question kind 'essay'"),
    ],
)
def test_invalid_answers_say_why(question: QuestionDef, value: Any, message: str) -> None:
    with pytest.raises(ValueError) as caught:
        validate_answer(question, value)
    assert str(caught.value) == message


@pytest.mark.parametrize("question", [TEXT, NUMBER, CHOICE])
def test_prefer_not_to_say_is_always_an_answer(question: QuestionDef) -> None:
    assert validate_answer(question, PREFER_NOT_TO_SAY) == PREFER_NOT_TO_SAY
    assert validate_answer(question, f" {PREFER_NOT_TO_SAY} ") == PREFER_NOT_TO_SAY


def test_prefer_not_to_say_can_be_refused() -> None:
    with pytest.raises(ValueError, match="please enter a number"):
        validate_answer(NUMBER, PREFER_NOT_TO_SAY, allow_prefer_not_to_say=False)
    with pytest.raises(ValueError, match="please choose one of the options"):
        validate_answer(CHOICE, PREFER_NOT_TO_SAY, allow_prefer_not_to_say=False)
    # For a text question it is just text.
    assert validate_answer(TEXT, "Prefer not", allow_prefer_not_to_say=False) == "Prefer not"


def test_default_demographics_accept_their_options() -> None:
    study = load_definition()
    for item in study.demographics:
        assert validate_answer(item, PREFER_NOT_TO_SAY) == PREFER_NOT_TO_SAY
        for option in item.options:
            assert validate_answer(item, option) == option
    assert validate_answer(study.question("age"), "35") == 35.0
