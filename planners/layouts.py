"""Object layouts of the study scenes, stored as JSON data files in ``planners/layouts/``.

File format (all positions in the Baxter base frame, metres)::

    {"name": "uncluttered-row", "description": "...", "frame": "base",
     "objects": [{"id": 1, "label": "A", "name": "red cube", "shape": "cube",
                  "color": "#D55E00", "position": [0.52, -0.06, -0.15]}, ...],
     "targets": [1, 2, 3, 4, 5]}

``label`` is the short mark shown on the object in the 3D view (and in ranking lists): the
shipped layouts use letters, since ranks are numbers; an optional ``name`` says what the object
is ("red cube"; default: the label). The optional ``targets`` lists the ids the robot may
reach for in a study (default: every object).

A layout is looked up by name (``"uncluttered-row"`` -> ``uncluttered_row.json``) or loaded from
an explicit path.  Every problem in a file raises its own ``ValueError`` naming the file and field.
"""

from __future__ import annotations

import importlib.resources
import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

LAYOUT_DIR = Path(str(importlib.resources.files("planners") / "layouts"))
LAYOUT_FRAME = "base"
# The unit of every position in a layout file and of Layout.positions (planners.clutter's
# LENGTH_UNITS name it; the published clutteredness depends on it).
LAYOUT_UNIT = "m"
SHAPES: tuple[str, ...] = ("cube", "cylinder")
_HEX_COLOR = re.compile(r"#[0-9A-Fa-f]{6}")
_LAYOUT_KEYS = frozenset({"name", "description", "frame", "objects"})
_OPTIONAL_LAYOUT_KEYS = frozenset({"targets"})
_OBJECT_KEYS = frozenset({"id", "label", "shape", "color", "position"})
_OPTIONAL_OBJECT_KEYS = frozenset({"name"})


@dataclass(frozen=True, eq=False)
class SceneObject:
    """One object on the table.  ``position`` is its centre in the base frame.  Shape: (3,).

    Compared by identity (it holds an array).
    """

    id: int
    label: str
    shape: str
    color: str
    position: np.ndarray
    name: str = ""

    def __post_init__(self) -> None:
        if isinstance(self.id, bool) or not isinstance(self.id, int):
            raise ValueError(f"id must be an integer, got {self.id!r}")
        if not isinstance(self.label, str) or not self.label.strip():
            raise ValueError(f"label must be a non-empty string, got {self.label!r}")
        if not isinstance(self.name, str):
            raise ValueError(f"name must be a string, got {self.name!r}")
        if not self.name.strip():
            object.__setattr__(self, "name", self.label)
        if self.shape not in SHAPES:
            raise ValueError(f"shape must be one of {SHAPES}, got {self.shape!r}")
        if not isinstance(self.color, str) or not _HEX_COLOR.fullmatch(self.color):
            raise ValueError(f"color must be a hex colour '#RRGGBB', got {self.color!r}")
        raw = self.position
        if isinstance(raw, list | tuple) and not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in raw
        ):
            raise ValueError(f"position must hold numbers, got {raw!r}")
        position = np.array(raw, dtype=float)
        if position.shape != (3,):
            raise ValueError(f"position must be 3-D [x, y, z], got shape {position.shape}")
        if not np.all(np.isfinite(position)):
            raise ValueError(f"position must be finite, got {position.tolist()}")
        position.setflags(write=False)
        object.__setattr__(self, "position", position)

    @property
    def rgb(self) -> tuple[int, int, int]:
        """``color`` as 0-255 integers (what viser's ``color=`` takes)."""
        return tuple(int(self.color[i : i + 2], 16) for i in (1, 3, 5))  # type: ignore[return-value]


@dataclass(frozen=True, eq=False)
class Layout:
    """A named set of objects in the base frame.  Compared by identity (it holds arrays)."""

    name: str
    description: str
    objects: tuple[SceneObject, ...]
    targets: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        if not isinstance(self.description, str):
            raise ValueError(f"description must be a string, got {self.description!r}")
        objects = tuple(self.objects)
        if not objects:
            raise ValueError("a layout needs at least one object")
        if not all(isinstance(o, SceneObject) for o in objects):
            raise ValueError("objects must be SceneObject instances")
        ids = [o.id for o in objects]
        duplicates = sorted({i for i in ids if ids.count(i) > 1})
        if duplicates:
            raise ValueError(f"object ids must be unique, repeated: {duplicates}")
        labels = [o.label for o in objects]
        repeated = sorted({lab for lab in labels if labels.count(lab) > 1})
        if repeated:
            raise ValueError(f"object labels must be unique, repeated: {repeated}")
        object.__setattr__(self, "objects", objects)
        targets = tuple(self.targets) or tuple(ids)
        if any(isinstance(t, bool) or not isinstance(t, int) for t in targets):
            raise ValueError(f"targets must be object ids (integers), got {list(targets)!r}")
        if len(set(targets)) != len(targets):
            raise ValueError(f"targets must not repeat an id, got {list(targets)!r}")
        unknown = sorted(set(targets) - set(ids))
        if unknown:
            raise ValueError(f"targets {unknown} are not object ids of this layout")
        object.__setattr__(self, "targets", targets)
        positions = np.array([o.position for o in objects])
        positions.setflags(write=False)
        object.__setattr__(self, "_positions", positions)

    @property
    def positions(self) -> np.ndarray:
        """Object centres in the base frame, in ``objects`` order.  Shape: (N, 3)."""
        return self._positions  # type: ignore[attr-defined]

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(o.id for o in self.objects)

    def by_id(self, object_id: int) -> SceneObject:
        """The object with this id; ValueError when there is none."""
        for o in self.objects:
            if o.id == object_id:
                return o
        raise ValueError(f"layout {self.name!r} has no object with id {object_id!r}")


def available_layouts() -> tuple[str, ...]:
    """Names of the layouts shipped in ``planners/layouts/``."""
    return tuple(sorted(p.stem.replace("_", "-") for p in LAYOUT_DIR.glob("*.json")))


def _resolve(name_or_path: str | Path) -> Path:
    if isinstance(name_or_path, Path):
        return name_or_path
    if not isinstance(name_or_path, str) or not name_or_path:
        raise ValueError(f"expected a layout name or a path, got {name_or_path!r}")
    if name_or_path.endswith(".json") or "/" in name_or_path or "\\" in name_or_path:
        return Path(name_or_path)
    path = LAYOUT_DIR / f"{name_or_path.replace('-', '_')}.json"
    if not path.is_file():
        raise ValueError(
            f"unknown layout {name_or_path!r}; available: {', '.join(available_layouts())}"
        )
    return path


def load_layout(name_or_path: str | Path) -> Layout:
    """Load and validate a layout by name (``"uncluttered-row"``) or from a JSON file path."""
    path = _resolve(name_or_path)
    if not path.is_file():
        raise ValueError(f"no layout file at {path}")
    try:
        raw = json.loads(path.read_text(encoding="utf-8"), parse_constant=_reject_constant)
    except ValueError as exc:  # JSONDecodeError, or a NaN/Infinity constant
        raise ValueError(f"{path}: not valid JSON ({exc})") from exc
    if not isinstance(raw, dict):
        raise ValueError(f"{path}: the top level must be a JSON object")
    missing = sorted(_LAYOUT_KEYS - raw.keys())
    if missing:
        raise ValueError(f"{path}: missing keys {missing}")
    unknown = sorted(raw.keys() - _LAYOUT_KEYS - _OPTIONAL_LAYOUT_KEYS)
    if unknown:
        raise ValueError(f"{path}: unknown keys {unknown}")
    if "targets" in raw and not isinstance(raw["targets"], list):
        raise ValueError(f"{path}: targets must be a list of object ids")
    if raw["frame"] != LAYOUT_FRAME:
        raise ValueError(f"{path}: frame must be {LAYOUT_FRAME!r}, got {raw['frame']!r}")
    if not isinstance(raw["objects"], list) or not raw["objects"]:
        raise ValueError(f"{path}: objects must be a non-empty list")

    objects = []
    for index, item in enumerate(raw["objects"]):
        where = f"{path}: objects[{index}]"
        if not isinstance(item, dict):
            raise ValueError(f"{where} must be a JSON object")
        missing = sorted(_OBJECT_KEYS - item.keys())
        if missing:
            raise ValueError(f"{where}: missing keys {missing}")
        unknown = sorted(item.keys() - _OBJECT_KEYS - _OPTIONAL_OBJECT_KEYS)
        if unknown:
            raise ValueError(f"{where}: unknown keys {unknown}")
        if not isinstance(item["position"], list):
            raise ValueError(f"{where}: position must be a list [x, y, z]")
        try:
            objects.append(SceneObject(**item))
        except ValueError as exc:
            raise ValueError(f"{where}: {exc}") from exc
    try:
        return Layout(
            name=raw["name"],
            description=raw["description"],
            objects=tuple(objects),
            targets=tuple(raw.get("targets", ())),
        )
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc


def _reject_constant(token: str) -> float:
    # json accepts NaN/Infinity by default; a position must be a finite number.
    raise ValueError(f"non-finite number {token} in layout file")


__all__ = [
    "LAYOUT_DIR",
    "SHAPES",
    "Layout",
    "SceneObject",
    "available_layouts",
    "load_layout",
]
