"""The layering rules of the code base, read from the imports of every module.

Every unit (``planners``, and each ``app.X`` module or subpackage) has a place in ``LAYERS``; a
module may import only from its own unit or a lower one, and no modules (nor units) import each
other in a circle. Imports inside functions count: a deferred import is still an arrow.
planners/ never imports app/ (other tools use it alone); app/experimenter/ never imports the
web framework (exports, analysis and scripts use it without a server).
"""

from __future__ import annotations

import ast
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("planners", "app")
# How many dotted parts name a unit: planners is one unit, app's units are app.X.
UNIT_DEPTH = {"planners": 1, "app": 2}
# Lowest first. app (its __init__) only names the package. The vocabulary and the API schemas
# import nothing of app: both are shapes of data that every layer above may speak (the study
# builds the participant's payload, a schema), and neither may reach the database (below core
# and models). The viewer draws and relays what the study tells it, so it sits below the study;
# the experimenter's tools read the study; app.simulate drives the whole product (its power
# simulation builds on the experimenter's analysis); app.services composes the running study's
# services (no web framework), the API serves them; app.main builds
# the server and app.__main__ is the command line over everything.
LAYERS: tuple[str, ...] = (
    "planners",
    "app",
    "app.vocabulary",
    "app.schemas",
    "app.core",
    "app.models",
    "app.crud",
    "app.viewer",
    "app.study",
    "app.experimenter",
    "app.simulate",
    "app.services",
    "app.api",
    "app.main",
    "app.__main__",
)


@dataclass(frozen=True)
class Arrow:
    """One import of one internal module by another (line: where it is written)."""

    source: str
    target: str
    line: int


def module_name(root: Path, path: Path) -> str:
    """The dotted name of a module file (a package's __init__ is the package)."""
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def import_arrows(root: Path, packages: Sequence[str]) -> list[Arrow]:
    """Every import (module level or inside a function) of one module of ``packages`` by
    another, relative imports resolved; ``from a import b`` names a.b when b is a module."""
    files = {
        module_name(root, p): p for pkg in packages for p in sorted((root / pkg).rglob("*.py"))
    }
    arrows = []
    for source, path in files.items():
        package = source if path.name == "__init__.py" else source.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join([*anchor, *([base] if base else [])])
                targets = [
                    f"{base}.{alias.name}" if f"{base}.{alias.name}" in files else base
                    for alias in node.names
                ]
            for target in dict.fromkeys(targets):
                while target and target not in files:  # `import a.b.c` of a name in a.b
                    target = target.rpartition(".")[0]
                if target and target != source:
                    arrows.append(Arrow(source, target, node.lineno))
    assert files, f"no modules under {', '.join(packages)}"
    return arrows


def unit_of(module: str, depth: Mapping[str, int]) -> str:
    """The unit a module belongs to (``app.study.page`` -> ``app.study``)."""
    parts = module.split(".")
    return ".".join(parts[: depth[parts[0]]])


def cycles(edges: Mapping[str, Iterable[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for other in edges.get(node, ()):
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in on_stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(edges):
        if node not in index:
            visit(node)
    return sorted(found)


@dataclass(frozen=True)
class Layering:
    """What breaks the layer order: unplaced units, upward arrows, module and unit circles."""

    unplaced: list[str]
    upward: list[str]
    module_cycles: list[list[str]]
    unit_cycles: list[list[str]]


def check_layering(
    root: Path, packages: Sequence[str], layers: Sequence[str], depth: Mapping[str, int]
) -> Layering:
    """Every breach of ``layers`` (lowest first) by the imports of ``packages`` under ``root``."""
    rank = {unit: i for i, unit in enumerate(layers)}
    arrows = import_arrows(root, packages)
    modules: dict[str, set[str]] = {}
    units: dict[str, set[str]] = {}
    upward = []
    for arrow in arrows:
        modules.setdefault(arrow.source, set()).add(arrow.target)
        source, target = unit_of(arrow.source, depth), unit_of(arrow.target, depth)
        if source != target:
            units.setdefault(source, set()).add(target)
        if source in rank and target in rank and rank[target] > rank[source]:
            upward.append(f"{arrow.source}:{arrow.line} imports {arrow.target}")
    seen = {unit_of(m, depth) for a in arrows for m in (a.source, a.target)}
    return Layering(
        unplaced=sorted(seen - set(rank)),
        upward=upward,
        module_cycles=cycles(modules),
        unit_cycles=cycles(units),
    )


def test_every_import_runs_down_and_none_in_a_circle() -> None:
    found = check_layering(ROOT, PACKAGES, LAYERS, UNIT_DEPTH)
    assert not found.unplaced, "give these units a place in LAYERS"
    assert not found.upward
    assert not found.module_cycles
    assert not found.unit_cycles


def _write(root: Path, files: Mapping[str, str]) -> None:
    for name, text in files.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


PLANTED_LAYERS = ("pkg", "pkg.low", "pkg.high")
PLANTED_DEPTH = {"pkg": 2}
SOUND_PACKAGE = {
    "pkg/__init__.py": "",
    "pkg/low/__init__.py": "",
    "pkg/low/a.py": "X = 1\n",
    "pkg/low/b.py": "from .a import X\n",
    "pkg/high/__init__.py": "",
    "pkg/high/c.py": "from pkg.low import a\nimport pkg.low.b\n",
}


def test_the_check_passes_a_sound_package(tmp_path: Path) -> None:
    _write(tmp_path, SOUND_PACKAGE)
    found = check_layering(tmp_path, ["pkg"], PLANTED_LAYERS, PLANTED_DEPTH)
    assert found == Layering(unplaced=[], upward=[], module_cycles=[], unit_cycles=[])
    arrows = {(a.source, a.target) for a in import_arrows(tmp_path, ["pkg"])}
    assert arrows == {("pkg.low.b", "pkg.low.a"), ("pkg.high.c", "pkg.low.a"),
                      ("pkg.high.c", "pkg.low.b")}  # fmt: skip


def test_the_check_catches_an_upward_import_inside_a_function(tmp_path: Path) -> None:
    _write(
        tmp_path,
        {**SOUND_PACKAGE, "pkg/low/a.py": "def f():\n    from pkg.high.c import Y\n    return Y\n"},
    )
    found = check_layering(tmp_path, ["pkg"], PLANTED_LAYERS, PLANTED_DEPTH)
    assert found.upward == ["pkg.low.a:2 imports pkg.high.c"]
    # c imports a and b (which imports a) back: the units and the modules now form circles.
    assert found.unit_cycles == [["pkg.high", "pkg.low"]]
    assert found.module_cycles == [["pkg.high.c", "pkg.low.a", "pkg.low.b"]]


def test_the_check_catches_a_cycle_within_a_unit(tmp_path: Path) -> None:
    _write(tmp_path, {**SOUND_PACKAGE, "pkg/low/a.py": "from . import b\n"})
    found = check_layering(tmp_path, ["pkg"], PLANTED_LAYERS, PLANTED_DEPTH)
    assert found.upward == [] and found.unit_cycles == []
    assert found.module_cycles == [["pkg.low.a", "pkg.low.b"]]


def test_the_check_names_a_unit_without_a_layer(tmp_path: Path) -> None:
    _write(tmp_path, {**SOUND_PACKAGE, "pkg/side.py": "import pkg.low.a\n"})
    found = check_layering(tmp_path, ["pkg"], PLANTED_LAYERS, PLANTED_DEPTH)
    assert found.unplaced == ["pkg.side"]


def imported_modules(package: str) -> dict[str, set[str]]:
    """Top-level names of every absolute import, per module file of the package."""
    found: dict[str, set[str]] = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        names: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names.add(node.module)
        found[str(path.relative_to(ROOT))] = names
    assert found, f"no modules under {package}"
    return found


@pytest.mark.parametrize(
    ("package", "forbidden"),
    [
        ("planners", ("app", "tests")),
        ("app", ("tests",)),  # the tests' own helpers (tests/support) never ship in the product
        ("app/experimenter", ("fastapi", "starlette", "uvicorn", "app.api", "app.main")),
        # The viewer is below the study; the power job runs the simulation as a child process.
        ("app/viewer", ("app.study",)),
        ("app/experimenter", ("app.simulate",)),
    ],
)
def test_a_package_does_not_import_what_it_must_not(
    package: str, forbidden: tuple[str, ...]
) -> None:
    offenders = {
        module: sorted(n for n in names if any(n == f or n.startswith(f + ".") for f in forbidden))
        for module, names in imported_modules(package).items()
    }
    assert not {m: n for m, n in offenders.items() if n}


def test_the_check_sees_imports() -> None:
    names = imported_modules("app/experimenter")["app/experimenter/overview.py"]
    assert "sqlalchemy" in names and "app.study.assignment" in names
