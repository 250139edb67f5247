"""A study whose motions fail the validity check does not start, and says which and why."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from app.study.definition_loader import load_definition
from app.study.runtime import build_runtime
from tests.support.paths import REPO_ROOT, SMALL_STUDY

ROOT = REPO_ROOT


def _through_the_clutter(tmp_path: Path) -> Path:
    """The small study, but a straight line to cluttered object M (id 13): it hits objects."""
    text = SMALL_STUDY.read_text(encoding="utf-8")
    text = text.replace(
        'layout = "uncluttered-row"\ntargets = [2]', 'layout = "cluttered-tools"\ntargets = [13]'
    )
    path = tmp_path / "study.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_the_runtime_refuses_an_invalid_motion(tmp_path: Path) -> None:
    definition = load_definition(_through_the_clutter(tmp_path))
    with pytest.raises(ValueError, match=r"cluttered-tools target M .*straight_line"):
        build_runtime(definition, rate_hz=30.0, cache_dir=tmp_path / "cache")


@pytest.mark.slow
def test_the_server_does_not_start_and_names_the_motion(tmp_path: Path) -> None:
    env = {
        **os.environ,
        "STUDY_DEFINITION": str(_through_the_clutter(tmp_path)),
        "STUDY_DATABASE_URL": f"sqlite:///{tmp_path / 'study.db'}",
        "STUDY_CACHE_DIR": str(tmp_path / "cache"),
        "STUDY_PORT": "0",
    }
    done = subprocess.run(
        [sys.executable, "-m", "app", "serve"], env=env, cwd=ROOT, capture_output=True,
        text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 2
    assert "invalid motions" in done.stderr and "target M" in done.stderr
    assert not (tmp_path / "study.db").exists()  # stopped before touching the database
