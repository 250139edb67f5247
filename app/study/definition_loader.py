"""Reading a study definition from TOML: every field checked, every problem named.

``load_definition`` validates the whole file up front and raises one ``ValueError`` per problem,
naming the file and the field path, e.g.
``default.toml: blocks[1].targets: 21 is not an object of layout 'cluttered-tools'``. Unknown keys
are rejected everywhere so that a typo cannot silently fall back to a default.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

from app.study.definition import (
    DECLINED_SUFFIX,
    DEFAULT_DEFINITION_PATH,
    DEFAULT_MAX_LENGTH,
    DEFAULT_MIN_SECTION_DURATION,
    DEFAULT_SECTION_CUT,
    DEFAULT_SECTION_PLAYBACK,
    DEFAULT_SECTION_TIMING,
    LAYOUT_FILE_SUFFIX,
    MIN_CHOICE_OPTIONS,
    MIN_RANKING_SIZE,
    MIN_SECTIONS,
    PREFER_NOT_TO_SAY,
    QUESTION_KINDS,
    REDIRECT_PREFIXES,
    SECTION_PLAYBACKS,
    BlockDef,
    CompletionDef,
    ConsentDef,
    PracticeDef,
    QuestionDef,
    StudyDefinition,
    ViewerDef,
)
from app.viewer.antialias import ANTIALIAS_CHOICES, DEFAULT_ANTIALIAS
from app.viewer.camera import Camera, Vec3
from app.vocabulary import BlockOrderPolicy
from planners import PLANNERS, load_layout
from planners.trajectory import SECTION_CUTS, SECTION_TIMINGS

# Names end up in URLs, DOM ids (#answer-<id>) and stored block orders: keep them plain.
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*")
# Completion codes are substituted into redirect URLs.
_CODE = re.compile(r"[A-Za-z0-9_-]+")

# Keys of each table: (required, optional).
_TOP_KEYS = (
    frozenset({"study", "blocks", "viewer", "consent", "instructions", "completion"}),
    frozenset({"practice", "questions", "demographics"}),
)
_STUDY_KEYS: tuple[frozenset[str], frozenset[str]] = (
    frozenset(
        {
            "name",
            "title",
            "planners",
            "sections",
            "rank_after_sections",
            "ranking_size",
            "block_order",
        }
    ),
    frozenset({"section_cut", "section_timing", "min_section_duration", "section_playback"}),
)
_BLOCK_KEYS = (
    frozenset({"name", "layout"}),
    frozenset({"targets", "viewer", "section_cut", "section_timing"}),
)
_BLOCK_VIEWER_KEYS: tuple[frozenset[str], frozenset[str]] = (
    frozenset({"camera_position", "camera_look_at"}),
    frozenset(),
)
_PRACTICE_KEYS: tuple[frozenset[str], frozenset[str]] = (
    frozenset({"block", "target", "planner"}),
    frozenset(),
)
_VIEWER_KEYS: tuple[frozenset[str], frozenset[str]] = (
    frozenset(
        {
            "camera_position",
            "camera_look_at",
            "allow_camera_control",
            "min_screen_width",
            "min_screen_height",
        }
    ),
    frozenset({"antialias"}),
)
_CONSENT_KEYS: tuple[frozenset[str], frozenset[str]] = (
    frozenset({"text", "agree_label", "decline_label"}),
    frozenset(),
)
_INSTRUCTIONS_KEYS: tuple[frozenset[str], frozenset[str]] = (frozenset({"text"}), frozenset())
_QUESTION_BASE_KEYS = frozenset({"id", "kind", "prompt"})
_QUESTION_KEYS = {  # per kind: (required, optional), on top of the base keys
    "text": (frozenset(), frozenset({"required", "max_length"})),
    "number": (frozenset(), frozenset({"required", "min", "max"})),
    "choice": (frozenset({"options"}), frozenset({"required", "other_text"})),
}
_COMPLETION_KEYS = (
    frozenset({"code", "decline_code"}),
    frozenset({"redirect_url", "decline_redirect_url"}),
)


def load_definition(path: str | Path | None = None) -> StudyDefinition:
    """Load and validate a study definition (None: the default study)."""
    path = DEFAULT_DEFINITION_PATH if path is None else Path(path)
    return _Loader(path).load()


class _Loader:
    """Reads one TOML file; every check raises ValueError('<file>: <field>: <problem>')."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.folder = path.resolve().parent

    def fail(self, where: str, problem: str) -> ValueError:
        return ValueError(
            f"{self.path}: {where}: {problem}" if where else f"{self.path}: {problem}"
        )

    def load(self) -> StudyDefinition:
        if not self.path.is_file():
            raise ValueError(f"{self.path}: no study definition file there")
        try:
            raw = tomllib.loads(self.path.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{self.path}: not valid TOML ({exc})") from exc
        self.keys("", raw, _TOP_KEYS)

        study = self.table("study", raw["study"], _STUDY_KEYS)
        name = self.name("study.name", study["name"])
        title = self.text("study.title", study["title"])
        planners = self.planners("study.planners", study["planners"])
        n_sections = self.integer("study.sections", study["sections"], minimum=MIN_SECTIONS)
        rank_after = self.rank_after("study.rank_after_sections", study, n_sections)
        block_order = study["block_order"]
        if block_order not in tuple(BlockOrderPolicy):
            raise self.fail(
                "study.block_order",
                f"must be one of {_quoted(tuple(p.value for p in BlockOrderPolicy))}",
            )

        section_cut = self.choice(
            "study.section_cut", study.get("section_cut", DEFAULT_SECTION_CUT), SECTION_CUTS
        )
        section_timing = self.choice(
            "study.section_timing",
            study.get("section_timing", DEFAULT_SECTION_TIMING),
            SECTION_TIMINGS,
        )
        section_playback = self.choice(
            "study.section_playback",
            study.get("section_playback", DEFAULT_SECTION_PLAYBACK),
            SECTION_PLAYBACKS,
        )
        min_section_duration = self.number(
            "study.min_section_duration",
            study.get("min_section_duration", DEFAULT_MIN_SECTION_DURATION),
        )
        if min_section_duration < 0:
            raise self.fail(
                "study.min_section_duration",
                f"must be 0 or more seconds, got {min_section_duration:g}",
            )

        blocks, object_counts, block_ids = self.blocks(raw["blocks"])
        ranking_size = self.integer(
            "study.ranking_size", study["ranking_size"], minimum=MIN_RANKING_SIZE
        )
        for block in blocks:
            if ranking_size > object_counts[block.name]:
                raise self.fail(
                    "study.ranking_size",
                    f"{ranking_size} is more than the {object_counts[block.name]} objects of "
                    f"block {block.name!r}",
                )
        practice = self.practice(raw["practice"], block_ids) if "practice" in raw else None
        questions = self.questions("questions", raw.get("questions", []), demographics=False)
        demographics = self.questions(
            "demographics", raw.get("demographics", []), demographics=True
        )
        ids = [q.id for q in questions + demographics]
        text_ids = {q.text_id for q in questions + demographics if q.text_id}
        # The export's <id>_declined column of each number on the demographics page.
        declined_ids = {f"{q.id}{DECLINED_SUFFIX}" for q in demographics if q.kind == "number"}
        for check in ("repeated", "text", "declined"):
            for index, item in enumerate(ids):
                field = "questions" if index < len(questions) else "demographics"
                offset = index if index < len(questions) else index - len(questions)
                if check == "repeated" and item in ids[:index]:
                    raise self.fail(f"{field}[{offset}].id", f"{item!r} is used by another item")
                if check == "text" and item in text_ids:  # another choice's other-option text
                    raise self.fail(
                        f"{field}[{offset}].id",
                        f"{item!r} is where another item's other_text answer is stored",
                    )
                if check == "declined" and item in declined_ids:
                    raise self.fail(
                        f"{field}[{offset}].id",
                        f"{item!r} is the export's column saying a number was declined",
                    )
        return StudyDefinition(
            name=name,
            title=title,
            planners=planners,
            n_sections=n_sections,
            rank_after_sections=rank_after,
            ranking_size=ranking_size,
            block_order=block_order,
            section_cut=section_cut,
            section_timing=section_timing,
            min_section_duration=min_section_duration,
            section_playback=section_playback,
            blocks=blocks,
            practice=practice,
            viewer=self.viewer(raw["viewer"]),
            consent=self.consent(raw["consent"]),
            instructions=self.text(
                "instructions.text",
                self.table("instructions", raw["instructions"], _INSTRUCTIONS_KEYS)["text"],
            ),
            questions=questions,
            demographics=demographics,
            completion=self.completion(raw["completion"]),
            source=str(self.path),
        )

    # -- tables -------------------------------------------------------------------------------

    def keys(
        self, where: str, raw: Mapping[str, Any], keys: tuple[frozenset[str], frozenset[str]]
    ) -> None:
        required, optional = keys
        missing = sorted(required - raw.keys())
        if missing:
            raise self.fail(where, f"missing keys {missing}")
        unknown = sorted(raw.keys() - required - optional)
        if unknown:
            allowed = ", ".join(sorted(required | optional))
            raise self.fail(where, f"unknown keys {unknown} (allowed: {allowed})")

    def table(
        self, where: str, raw: Any, keys: tuple[frozenset[str], frozenset[str]]
    ) -> dict[str, Any]:
        if not isinstance(raw, dict):
            raise self.fail(where, f"must be a table ([{where}])")
        self.keys(where, raw, keys)
        return raw

    def array_of_tables(self, where: str, raw: Any) -> list[dict[str, Any]]:
        if not isinstance(raw, list) or not all(isinstance(item, dict) for item in raw):
            raise self.fail(where, f"must be an array of tables ([[{where}]])")
        return raw

    def blocks(
        self, raw: Any
    ) -> tuple[tuple[BlockDef, ...], dict[str, int], dict[str, tuple[int, ...]]]:
        """The blocks, each block's object count and each block's object ids."""
        items = self.array_of_tables("blocks", raw)
        if not items:
            raise self.fail("blocks", "a study needs at least one block")
        blocks: list[BlockDef] = []
        counts: dict[str, int] = {}
        object_ids: dict[str, tuple[int, ...]] = {}
        for index, item in enumerate(items):
            where = f"blocks[{index}]"
            self.keys(where, item, _BLOCK_KEYS)
            name = self.name(f"{where}.name", item["name"])
            if name in counts:
                raise self.fail(f"{where}.name", f"{name!r} is already the name of another block")
            written = self.text(f"{where}.layout", item["layout"])
            layout_ref = (
                str((self.folder / written).resolve())
                if written.endswith(LAYOUT_FILE_SUFFIX)
                else written
            )
            try:
                layout = load_layout(layout_ref)
            except ValueError as exc:
                raise self.fail(f"{where}.layout", str(exc)) from exc
            targets = layout.targets
            if "targets" in item:
                targets = self.integers(f"{where}.targets", item["targets"])
                if not targets:
                    raise self.fail(f"{where}.targets", "must list at least one object id")
                for target in targets:
                    if target not in layout.ids:
                        raise self.fail(
                            f"{where}.targets",
                            f"{target} is not an object of layout {layout.name!r}",
                        )
            camera = (
                self.block_camera(f"{where}.viewer", item["viewer"]) if "viewer" in item else None
            )
            section_cut = (
                self.choice(f"{where}.section_cut", item["section_cut"], SECTION_CUTS)
                if "section_cut" in item
                else None
            )
            section_timing = (
                self.choice(f"{where}.section_timing", item["section_timing"], SECTION_TIMINGS)
                if "section_timing" in item
                else None
            )
            blocks.append(
                BlockDef(
                    name=name,
                    layout=layout_ref,
                    targets=targets,
                    camera=camera,
                    section_cut=section_cut,
                    section_timing=section_timing,
                )
            )
            counts[name] = len(layout.objects)
            object_ids[name] = layout.ids
        return tuple(blocks), counts, object_ids

    def block_camera(self, where: str, raw: Any) -> Camera:
        item = self.table(where, raw, _BLOCK_VIEWER_KEYS)
        position = self.vector(f"{where}.camera_position", item["camera_position"])
        look_at = self.vector(f"{where}.camera_look_at", item["camera_look_at"])
        if position == look_at:
            raise self.fail(f"{where}.camera_look_at", "must differ from camera_position")
        return Camera(position=position, look_at=look_at)

    def practice(self, raw: Any, block_ids: Mapping[str, tuple[int, ...]]) -> PracticeDef:
        item = self.table("practice", raw, _PRACTICE_KEYS)
        block = self.text("practice.block", item["block"])
        if block not in block_ids:
            raise self.fail(
                "practice.block", f"{block!r} is not a block; the blocks: {', '.join(block_ids)}"
            )
        target = self.integer("practice.target", item["target"])
        if target not in block_ids[block]:
            raise self.fail(
                "practice.target", f"{target} is not an object of the layout of block {block!r}"
            )
        planner = self.text("practice.planner", item["planner"])
        if planner not in PLANNERS:
            raise self.fail("practice.planner", _unknown_planner(planner))
        return PracticeDef(block=block, target=target, planner=planner)

    def viewer(self, raw: Any) -> ViewerDef:
        item = self.table("viewer", raw, _VIEWER_KEYS)
        position = self.vector("viewer.camera_position", item["camera_position"])
        look_at = self.vector("viewer.camera_look_at", item["camera_look_at"])
        if position == look_at:
            raise self.fail("viewer.camera_look_at", "must differ from camera_position")
        return ViewerDef(
            camera=Camera(position=position, look_at=look_at),
            allow_camera_control=self.boolean(
                "viewer.allow_camera_control", item["allow_camera_control"]
            ),
            min_screen_width=self.integer(
                "viewer.min_screen_width", item["min_screen_width"], minimum=1
            ),
            min_screen_height=self.integer(
                "viewer.min_screen_height", item["min_screen_height"], minimum=1
            ),
            antialias=self.choice(
                "viewer.antialias", item.get("antialias", DEFAULT_ANTIALIAS), ANTIALIAS_CHOICES
            ),
        )

    def consent(self, raw: Any) -> ConsentDef:
        item = self.table("consent", raw, _CONSENT_KEYS)
        return ConsentDef(
            text=self.text("consent.text", item["text"]),
            agree_label=self.text("consent.agree_label", item["agree_label"]),
            decline_label=self.text("consent.decline_label", item["decline_label"]),
        )

    def questions(self, field: str, raw: Any, *, demographics: bool) -> tuple[QuestionDef, ...]:
        return tuple(
            self.question(f"{field}[{index}]", item, demographics=demographics)
            for index, item in enumerate(self.array_of_tables(field, raw))
        )

    def question(self, where: str, item: dict[str, Any], *, demographics: bool) -> QuestionDef:
        missing = sorted(_QUESTION_BASE_KEYS - item.keys())
        if missing:
            raise self.fail(where, f"missing keys {missing}")
        kind = item["kind"]
        if kind not in QUESTION_KINDS:
            raise self.fail(f"{where}.kind", f"must be one of {_quoted(QUESTION_KINDS)}")
        required, optional = _QUESTION_KEYS[kind]
        self.keys(where, item, (_QUESTION_BASE_KEYS | required, optional))
        question = QuestionDef(
            id=self.name(f"{where}.id", item["id"]),
            kind=kind,
            prompt=self.text(f"{where}.prompt", item["prompt"]),
            required=self.boolean(f"{where}.required", item.get("required", True)),
        )
        if kind == "text":
            max_length = self.integer(
                f"{where}.max_length", item.get("max_length", DEFAULT_MAX_LENGTH), minimum=1
            )
            return replace(question, max_length=max_length)
        if kind == "number":
            low = self.number(f"{where}.min", item["min"]) if "min" in item else None
            high = self.number(f"{where}.max", item["max"]) if "max" in item else None
            if low is not None and high is not None and low > high:
                raise self.fail(f"{where}.min", f"{low:g} is greater than max {high:g}")
            return replace(question, min=low, max=high)
        options = item["options"]
        if not isinstance(options, list) or not all(isinstance(o, str) for o in options):
            raise self.fail(f"{where}.options", "must be a list of strings")
        options = [o.strip() for o in options]
        if len(options) < MIN_CHOICE_OPTIONS:
            raise self.fail(f"{where}.options", f"must list at least {MIN_CHOICE_OPTIONS} options")
        for index, option in enumerate(options):
            if not option:
                raise self.fail(f"{where}.options", "an option is empty")
            if option in options[:index]:
                raise self.fail(f"{where}.options", f"{option!r} is repeated")
            if demographics and option == PREFER_NOT_TO_SAY:
                raise self.fail(
                    f"{where}.options",
                    f"{PREFER_NOT_TO_SAY!r} is offered on every demographics item already",
                )
        other_text = self.boolean(f"{where}.other_text", item.get("other_text", False))
        return replace(question, options=tuple(options), other_text=other_text)

    def completion(self, raw: Any) -> CompletionDef:
        item = self.table("completion", raw, _COMPLETION_KEYS)
        return CompletionDef(
            code=self.code("completion.code", item["code"]),
            redirect_url=self.url("completion.redirect_url", item.get("redirect_url", "")),
            decline_code=self.code("completion.decline_code", item["decline_code"]),
            decline_redirect_url=self.url(
                "completion.decline_redirect_url", item.get("decline_redirect_url", "")
            ),
        )

    # -- values -------------------------------------------------------------------------------

    def text(self, where: str, value: Any) -> str:
        if not isinstance(value, str):
            raise self.fail(where, f"must be a string, got {value!r}")
        if not value.strip():
            raise self.fail(where, "must not be empty")
        return value.strip()

    def name(self, where: str, value: Any) -> str:
        value = self.text(where, value)
        if not _NAME.fullmatch(value):
            raise self.fail(
                where,
                f"{value!r} must start with a letter or digit and use only letters, digits, "
                "'-' and '_'",
            )
        return value

    def code(self, where: str, value: Any) -> str:
        value = self.text(where, value)
        if not _CODE.fullmatch(value):
            raise self.fail(where, f"{value!r} must be letters, digits, '-' and '_' only")
        return value

    def url(self, where: str, value: Any) -> str | None:
        if not isinstance(value, str):
            raise self.fail(where, f"must be a string, got {value!r}")
        value = value.strip()
        if not value:
            return None
        if not value.startswith(REDIRECT_PREFIXES):
            raise self.fail(where, f"{value!r} must start with https:// or http://")
        return value

    def choice(self, where: str, value: Any, choices: tuple[str, ...]) -> str:
        if value not in choices:
            raise self.fail(where, f"must be one of {_quoted(choices)}, got {value!r}")
        return str(value)

    def boolean(self, where: str, value: Any) -> bool:
        if not isinstance(value, bool):
            raise self.fail(where, f"must be true or false, got {value!r}")
        return value

    def integer(self, where: str, value: Any, *, minimum: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(where, f"must be an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.fail(where, f"must be at least {minimum}, got {value}")
        return value

    def number(self, where: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(where, f"must be a number, got {value!r}")
        if not math.isfinite(value):
            raise self.fail(where, f"must be finite, got {value!r}")
        return float(value)

    def integers(self, where: str, value: Any) -> tuple[int, ...]:
        if not isinstance(value, list) or not all(
            isinstance(v, int) and not isinstance(v, bool) for v in value
        ):
            raise self.fail(where, f"must be a list of integers, got {value!r}")
        for index, v in enumerate(value):
            if v in value[:index]:
                raise self.fail(where, f"{v} is repeated")
        return tuple(value)

    def vector(self, where: str, value: Any) -> Vec3:
        if (
            not isinstance(value, list)
            or len(value) != 3
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
            or not all(math.isfinite(v) for v in value)
        ):
            raise self.fail(where, f"must be 3 finite numbers [x, y, z], got {value!r}")
        return (float(value[0]), float(value[1]), float(value[2]))

    def planners(self, where: str, value: Any) -> tuple[str, ...]:
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise self.fail(where, f"must be a list of planner names, got {value!r}")
        if not value:
            raise self.fail(where, "must name at least one planner")
        for index, planner in enumerate(value):
            if planner not in PLANNERS:
                raise self.fail(where, _unknown_planner(planner))
            if planner in value[:index]:
                raise self.fail(where, f"{planner!r} is repeated")
        return tuple(value)

    def rank_after(self, where: str, study: Mapping[str, Any], n_sections: int) -> tuple[int, ...]:
        sections = self.integers(where, study["rank_after_sections"])
        if not sections:
            raise self.fail(where, "must name at least one section")
        for section in sections:
            if not 1 <= section <= n_sections - 1:
                raise self.fail(
                    where, f"{section} is not a section in 1..{n_sections - 1} (sections - 1)"
                )
        return tuple(sorted(sections))


def _quoted(values: tuple[str, ...]) -> str:
    return ", ".join(repr(v) for v in values)


def _unknown_planner(planner: Any) -> str:
    return f"unknown planner {planner!r}; valid planners: {_quoted(tuple(PLANNERS))}"
