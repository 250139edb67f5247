"""The layering rules of the code base, read from the imports of every module.

planners/ never imports app/ (other tools use it alone); app/experimenter/ never imports the
web framework (exports, analysis and scripts use it without a server).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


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
        ("planners", ("app",)),
        ("app/experimenter", ("fastapi", "starlette", "uvicorn", "app.api", "app.main")),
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
