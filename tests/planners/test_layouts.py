"""Layout data files: the shipped row and every validation error."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from planners.baxter import TABLE
from planners.clutter import clutteredness
from planners.layouts import LAYOUT_DIR, Layout, SceneObject, available_layouts, load_layout

ROW_FILE = LAYOUT_DIR / "uncluttered_row.json"


def test_the_row_loads() -> None:
    layout = load_layout("uncluttered-row")
    assert layout.name == "uncluttered-row" and layout.description
    assert layout.ids == (1, 2, 3, 4, 5)
    assert [o.label for o in layout.objects] == ["A", "B", "C", "D", "E"]  # numbers are ranks
    names = ["red cube", "blue cube", "green cube", "orange cube", "pink cube"]
    assert [o.name for o in layout.objects] == names
    assert {o.shape for o in layout.objects} == {"cube"}
    assert len({o.color.lower() for o in layout.objects}) == 5
    positions = layout.positions
    assert positions.shape == (5, 3)
    np.testing.assert_allclose(positions[:, 1], [-0.06, -0.26, -0.46, -0.66, -0.86])
    np.testing.assert_allclose(positions[:, 2], -0.15)
    assert np.ptp(positions[:, 0]) == 0  # still a straight row, only shifted in x
    np.testing.assert_allclose(np.diff(positions[:, 1]), -0.20)
    assert layout.by_id(3).rgb == tuple(
        int(layout.by_id(3).color[i : i + 2], 16) for i in (1, 3, 5)
    )


def _lab(color: str) -> np.ndarray:
    """sRGB '#RRGGBB' -> CIELAB (D65)."""
    c = np.array([int(color[i : i + 2], 16) for i in (1, 3, 5)]) / 255
    c = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    m = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
    xyz = m @ c / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > 0.008856, np.cbrt(xyz), 7.787 * xyz + 16 / 116)
    return np.array([116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])])


def test_the_cluttered_tool_layout_loads() -> None:
    layout = load_layout("cluttered-tools")
    assert len(layout.objects) == 20 and len(layout.targets) == 10
    assert set(layout.targets) <= set(layout.ids)
    assert len({o.label for o in layout.objects}) == 20
    assert all(o.name and o.name != o.label for o in layout.objects)  # every object is named
    xy = layout.positions[:, :2]
    gaps = np.linalg.norm(xy[:, None] - xy[None], axis=2) + np.eye(20)
    assert gaps.min() >= 0.09 - 1e-9  # "at least 9 cm apart"
    np.testing.assert_allclose(layout.positions[:, 2], -0.15)
    np.testing.assert_allclose(np.ptp(xy, axis=0), [0.38, 0.76], atol=0.005)  # "0.38 x 0.76 m"
    assert abs(clutteredness(xy, variant="paper") - 0.06) <= 0.005  # the paper's 0.06
    assert f"xi = {clutteredness(xy, variant='paper'):.3f}" in layout.description
    assert TABLE.contains_xy(xy).all()


def test_cluttered_names_match_shapes_and_colours_differ() -> None:
    layout = load_layout("cluttered-tools")
    for o in layout.objects:
        assert o.name.endswith({"cube": " cube", "cylinder": " can"}[o.shape]), o.name
    shapes = [o.shape for o in layout.objects]
    assert shapes.count("cube") == shapes.count("cylinder") == 10  # "10 cubes and 10 cans"
    assert len({o.name for o in layout.objects}) == 20
    labs = np.array([_lab(o.color) for o in layout.objects])
    delta = np.linalg.norm(labs[:, None] - labs[None], axis=2) + 1e3 * np.eye(20)
    assert delta.min() >= 25.0  # "no two closer than 25 CIELAB units"


def test_cluttered_targets_are_the_described_ones() -> None:
    layout = load_layout("cluttered-tools")
    labels = [layout.by_id(t).label for t in layout.targets]
    assert ", ".join(labels) in layout.description
    targets = np.array([layout.by_id(t).position[:2] for t in layout.targets])
    np.testing.assert_allclose(np.ptp(targets, axis=0), np.ptp(layout.positions[:, :2], axis=0))


def test_the_row_colours_are_okabe_ito() -> None:
    okabe_ito = {"#E69F00", "#56B4E9", "#009E73", "#F0E442", "#0072B2", "#D55E00", "#CC79A7"}
    colours = [o.color.upper() for o in load_layout("uncluttered-row").objects]
    assert len(set(colours)) == 5 and set(colours) <= okabe_ito


def test_optional_fields_default_sensibly(tmp_path: Path) -> None:
    row = load_layout("uncluttered-row")
    assert row.targets == row.ids  # every object may be a target
    unnamed = _valid()
    del unnamed["objects"][0]["name"]
    path = tmp_path / "unnamed.json"
    path.write_text(json.dumps(unnamed))
    first = load_layout(path).objects[0]
    assert first.name == first.label == "A"


def test_lookup_by_name_file_name_and_path() -> None:
    assert "uncluttered-row" in available_layouts()
    for key in ("uncluttered-row", "uncluttered_row", ROW_FILE, str(ROW_FILE)):
        assert load_layout(key).ids == (1, 2, 3, 4, 5)


def test_loaded_arrays_are_read_only() -> None:
    layout = load_layout("uncluttered-row")
    with pytest.raises(ValueError):
        layout.positions[0, 0] = 1.0
    with pytest.raises(ValueError):
        layout.objects[0].position[0] = 1.0


def test_unknown_names_and_missing_files(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown layout 'nope'; available: .*uncluttered-row"):
        load_layout("nope")
    with pytest.raises(ValueError, match="no layout file"):
        load_layout(tmp_path / "missing.json")
    with pytest.raises(ValueError, match="expected a layout name or a path"):
        load_layout("")
    with pytest.raises(ValueError, match="by_id|no object with id 9"):
        load_layout("uncluttered-row").by_id(9)


def _valid() -> dict:
    return json.loads(ROW_FILE.read_text())


def _set(path: tuple, value):
    def mutate(doc: dict) -> None:
        target = doc
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return mutate


def _drop(path: tuple):
    def mutate(doc: dict) -> None:
        target = doc
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]

    return mutate


BAD_FILES = [
    (_drop(("name",)), r"missing keys \['name'\]"),
    (_set(("colour",), "red"), r"unknown keys \['colour'\]"),
    (_set(("name",), ""), "name must be a non-empty string"),
    (_set(("description",), 3), "description must be a string"),
    (_set(("frame",), "world"), "frame must be 'base'"),
    (_set(("objects",), []), "objects must be a non-empty list"),
    (_set(("objects",), {"id": 1}), "objects must be a non-empty list"),
    (_set(("objects", 0), [1, 2]), r"objects\[0\] must be a JSON object"),
    (_drop(("objects", 2, "color")), r"objects\[2\]: missing keys \['color'\]"),
    (_set(("objects", 2, "size"), 0.05), r"objects\[2\]: unknown keys \['size'\]"),
    (_set(("objects", 1, "id"), 1), r"object ids must be unique, repeated: \[1\]"),
    (_set(("objects", 1, "label"), "A"), r"object labels must be unique, repeated: \['A'\]"),
    (_set(("objects", 0, "id"), "1"), r"objects\[0\]: id must be an integer"),
    (_set(("objects", 0, "id"), True), r"objects\[0\]: id must be an integer"),
    (_set(("objects", 0, "id"), 1.5), r"objects\[0\]: id must be an integer"),
    (_set(("objects", 0, "label"), " "), "label must be a non-empty string"),
    (_set(("objects", 0, "shape"), "sphere"), "shape must be one of"),
    (_set(("objects", 0, "color"), "red"), "hex colour"),
    (_set(("objects", 0, "color"), "#12345"), "hex colour"),
    (_set(("objects", 0, "color"), "#GG0000"), "hex colour"),
    (_set(("objects", 0, "position"), [0.5, 0.1]), r"position must be 3-D"),
    (_set(("objects", 0, "position"), [0.5, 0.1, 0.0, 1.0]), r"position must be 3-D"),
    (_set(("objects", 0, "position"), [[0.5, 0.1, 0.0]]), "position must hold numbers"),
    (_set(("objects", 0, "position"), ["0.5", 0.1, 0.0]), "position must hold numbers"),
    (_set(("objects", 0, "position"), [True, 0.1, 0.0]), "position must hold numbers"),
    (_set(("objects", 0, "position"), "0.5 0.1 0"), r"position must be a list"),
    (_set(("objects", 0, "position"), [1e309, 0.1, 0.0]), "non-finite number Infinity"),
    (_set(("objects", 0, "name"), 3), "name must be a string"),
    (_set(("targets",), 3), "targets must be a list of object ids"),
    (_set(("targets",), [1, 9]), r"targets \[9\] are not object ids"),
    (_set(("targets",), [1, 1]), "targets must not repeat an id"),
    (_set(("targets",), ["1"]), "targets must be object ids"),
]


@pytest.mark.parametrize(("mutate", "message"), BAD_FILES)
def test_invalid_files_are_rejected(tmp_path: Path, mutate, message) -> None:
    doc = copy.deepcopy(_valid())
    mutate(doc)
    path = tmp_path / "layout.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=message) as info:
        load_layout(path)
    assert str(path) in str(info.value)  # every message names the file


@pytest.mark.parametrize(
    "text", ["{not json", "[1, 2, 3]", '{"objects": [{"position": [NaN, 0, 0]}]}'], ids=str
)
def test_malformed_json_is_rejected(tmp_path: Path, text: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(ValueError, match="not valid JSON|top level must be a JSON object"):
        load_layout(path)


def test_dataclasses_validate_when_built_directly() -> None:
    obj = SceneObject(id=1, label="a", shape="cylinder", color="#00ff00", position=(0.5, 0, 0))
    assert obj.position.dtype == float and obj.rgb == (0, 255, 0)
    with pytest.raises(ValueError, match="position must be finite"):
        SceneObject(id=1, label="a", shape="cube", color="#00FF00", position=np.array([np.nan] * 3))
    with pytest.raises(ValueError, match="at least one object"):
        Layout(name="x", description="", objects=())
    with pytest.raises(ValueError, match="SceneObject instances"):
        Layout(name="x", description="", objects=({"id": 1},))  # type: ignore[arg-type]
    with pytest.raises(AttributeError):
        obj.label = "b"  # type: ignore[misc]
