"""The study definition: everything a study shows, schedules and asks, as frozen dataclasses.

A researcher adapts a study by editing its TOML file (see ``default.toml``); nothing in the code
names blocks, targets, texts or questions. ``definition_loader.load_definition`` reads and
validates the file into these classes.

``StudyDefinition.hash`` identifies the study's content (not its formatting or location); it is
stamped on every participant at enrolment.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict, dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

from app.core import resources
from app.viewer.antialias import DEFAULT_ANTIALIAS
from app.viewer.camera import Camera

DEFAULT_DEFINITION_PATH = resources.DEFAULT_DEFINITION_PATH
PREFER_NOT_TO_SAY = "Prefer not to say"
QUESTION_KINDS: tuple[str, ...] = ("text", "number", "choice")
DEFAULT_MAX_LENGTH = 2000
OTHER_TEXT_SUFFIX = "_text"  # a choice's other-option text is stored as <id>_text
DECLINED_SUFFIX = "_declined"  # the export's column: a number of the demographics declined
OTHER_TEXT_MAX_LENGTH = 200
MIN_SECTIONS = 2  # a ranking needs a section after it that completes the reach
MIN_RANKING_SIZE = 2
MIN_CHOICE_OPTIONS = 2
REDIRECT_PREFIXES: tuple[str, ...] = ("https://", "http://")
LAYOUT_FILE_SUFFIX = ".json"  # such layouts are paths relative to the TOML file's folder
# How a section plays: "continue" from the pause, or "from_start" (before each ranking, the
# motion replays from the home pose up to the cut; asked for by the paper's participants).
SECTION_PLAYBACKS: tuple[str, ...] = ("continue", "from_start")
# Defaults when a study file leaves them out: what the published study script did (cuts at
# floor(k N / 3) of the N waypoints, each section its own motion from rest to rest), and
# playback that continues, as in the paper's study.
DEFAULT_SECTION_CUT = "waypoints"
DEFAULT_SECTION_TIMING = "rest_to_rest"
DEFAULT_SECTION_PLAYBACK = "continue"
# Seconds: no section of any motion may be shorter (the validity check at start-up). Every
# section of the default study lasts at least 0.8 s at its peak speed.
DEFAULT_MIN_SECTION_DURATION = 0.75


@dataclass(frozen=True)
class BlockDef:
    """A block of trials on one table layout; ``layout`` is what ``load_layout`` takes.

    ``camera``: the block's own viewpoint while its layout is shown (``[blocks.viewer]``;
    None: ``[viewer]``'s);
    ``section_cut`` / ``section_timing``: the block's own (None: the study's).
    """

    name: str
    layout: str
    targets: tuple[int, ...]
    camera: Camera | None = None
    section_cut: str | None = None
    section_timing: str | None = None


@dataclass(frozen=True)
class PracticeDef:
    """The practice trial: a reach for ``target`` of block ``block``'s layout with ``planner``."""

    block: str
    target: int
    planner: str


@dataclass(frozen=True)
class ViewerDef:
    """The 3D view: the study's camera and the smallest usable window."""

    camera: Camera
    allow_camera_control: bool
    min_screen_width: int
    min_screen_height: int
    antialias: str = DEFAULT_ANTIALIAS  # one of ANTIALIAS_CHOICES


@dataclass(frozen=True)
class QuestionDef:
    """One question; ``options`` for "choice", ``min``/``max`` for "number", ``max_length`` text.

    A choice with ``other_text`` opens a text field when its last option (e.g. "Self-described")
    is chosen; that text is stored and exported under ``text_id``.
    """

    id: str
    kind: str
    prompt: str
    required: bool = True
    options: tuple[str, ...] = ()
    min: float | None = None
    max: float | None = None
    max_length: int = DEFAULT_MAX_LENGTH
    other_text: bool = False

    @property
    def other_option(self) -> str | None:
        """The option that opens the text field (the last one), or None."""
        return self.options[-1] if self.other_text and self.options else None

    @property
    def text_id(self) -> str | None:
        """Where the other option's text is stored, or None."""
        return f"{self.id}{OTHER_TEXT_SUFFIX}" if self.other_text else None


@dataclass(frozen=True)
class ConsentDef:
    """The consent page: plain text (paragraphs split by blank lines) and the two buttons."""

    text: str
    agree_label: str
    decline_label: str


@dataclass(frozen=True)
class CompletionDef:
    """Codes shown at the end; redirect URLs may contain ``{code}`` (None: no redirect)."""

    code: str
    redirect_url: str | None
    decline_code: str
    decline_redirect_url: str | None


@dataclass(frozen=True, kw_only=True)
class StudyDefinition:
    """A whole study as loaded from its TOML file (``source``)."""

    name: str
    title: str
    planners: tuple[str, ...]
    n_sections: int
    rank_after_sections: tuple[int, ...]  # ascending, each in 1..n_sections-1
    ranking_size: int
    block_order: str
    section_cut: str  # planners.trajectory SECTION_CUTS; blocks may override it
    section_timing: str  # planners.trajectory SECTION_TIMINGS; blocks may override it
    min_section_duration: float  # seconds
    section_playback: str  # SECTION_PLAYBACKS
    blocks: tuple[BlockDef, ...]
    practice: PracticeDef | None
    viewer: ViewerDef
    consent: ConsentDef
    instructions: str
    questions: tuple[QuestionDef, ...]
    demographics: tuple[QuestionDef, ...]
    completion: CompletionDef
    source: str

    @cached_property  # checked on every step of every participant
    def hash(self) -> str:
        """SHA-256 (hex) of the definition's content: formatting, comments and location aside."""
        content = asdict(self)
        del content["source"]
        folder = Path(self.source).parent if self.source else None
        # Hashed under the study file's keys (camera_position, camera_look_at).
        content["viewer"] |= _camera_keys(content["viewer"].pop("camera"))
        for block in content["blocks"]:
            if block["camera"] is not None:
                block["camera"] = _camera_keys(block["camera"])
            for optional in ("camera", "section_cut", "section_timing"):
                if block[optional] is None:  # unset block options leave the hash as it was
                    del block[optional]
            # Layout files are resolved to absolute paths on load; hash them as written
            # relative to the definition so moving the study folder keeps its hash.
            if folder is not None and block["layout"].endswith(LAYOUT_FILE_SUFFIX):
                block["layout"] = Path(os.path.relpath(block["layout"], folder)).as_posix()
        canonical = json.dumps(content, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
        return hashlib.sha256(canonical.encode()).hexdigest()

    @property
    def n_trials(self) -> int:
        """Trials per participant: the practice (0 or 1) and every (block, target, planner)."""
        practice = 0 if self.practice is None else 1
        return practice + sum(len(block.targets) for block in self.blocks) * len(self.planners)

    @property
    def layout_names(self) -> dict[str, str]:
        """Block name -> layout (a name or a file path, as ``load_layout`` takes it)."""
        return {block.name: block.layout for block in self.blocks}

    def block(self, name: str) -> BlockDef:
        """The block called ``name``; KeyError naming the known blocks otherwise."""
        for block in self.blocks:
            if block.name == name:
                return block
        known = ", ".join(block.name for block in self.blocks)
        raise KeyError(f"unknown block {name!r}; the study's blocks: {known}")

    def camera_of(self, block_name: str) -> Camera:
        """The camera while this block's layout is shown: the block's own, else the study's."""
        return self.block(block_name).camera or self.viewer.camera

    def sectioning_of(self, block_name: str) -> tuple[str, str]:
        """(section_cut, section_timing) of this block's motions: its own, else the study's."""
        block = self.block(block_name)
        return (
            block.section_cut or self.section_cut,
            block.section_timing or self.section_timing,
        )

    def plays_from_start(self, section: int) -> bool:
        """Whether this section's play starts at the home pose (``section_playback``)."""
        return self.section_playback == "from_start" and section in self.rank_after_sections

    def question(self, item_id: str) -> QuestionDef:
        """The question or demographics item with this id; KeyError otherwise."""
        for question in self.questions + self.demographics:
            if question.id == item_id:
                return question
        raise KeyError(f"unknown question id {item_id!r}")


def _camera_keys(camera: dict[str, Any]) -> dict[str, Any]:
    """A camera (as `asdict` gives it) under the study file's keys."""
    return {"camera_position": camera["position"], "camera_look_at": camera["look_at"]}
