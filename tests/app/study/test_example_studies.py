"""The example studies under studies/ that the README's commands use: each loads, every motion
it schedules can be played, and the README shows the shipped layout as it is."""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path

import pytest

from app.study.definition_loader import load_definition
from app.study.runtime import StudyRuntime
from tests.support.paths import REPO_ROOT

REPO = REPO_ROOT
STUDIES = sorted((REPO / "studies").glob("*.toml"))


def test_the_readme_names_example_studies_that_exist() -> None:
    readme = (REPO / "README.md").read_text()
    named = set(re.findall(r"studies/[\w-]+\.(?:toml|json)", readme))
    assert "studies/kitchen.toml" in named
    assert {name for name in named if not (REPO / name).is_file()} == set()


@pytest.mark.parametrize("path", STUDIES, ids=lambda p: p.name)
def test_an_example_study_loads_and_every_motion_plays(
    path: Path, study_runtimes: Callable[[Path], StudyRuntime]
) -> None:
    definition = load_definition(path)
    runtime = study_runtimes(path)  # raises if one fails
    assert len(runtime.motions) >= definition.n_trials - 1  # the practice may be a study motion
    assert runtime.watch_seconds() > 0


def test_the_readme_shows_the_kitchen_layout_as_shipped() -> None:
    readme = (REPO / "docs" / "study-definition.md").read_text()
    shown = re.search(r"```json\n(\{\"name\": \"kitchen\".*?)```", readme, re.DOTALL)
    assert shown is not None
    shipped = json.loads((REPO / "studies" / "kitchen.json").read_text())
    assert json.loads(shown.group(1)) == shipped
