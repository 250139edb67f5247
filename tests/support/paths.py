"""Where the checkout, the test studies and the tests' artifacts are."""

from __future__ import annotations

from pathlib import Path

SUPPORT = Path(__file__).resolve().parent
REPO_ROOT = SUPPORT.parents[1]
ARTIFACTS = REPO_ROOT / "test-artifacts"  # screenshots and server logs, kept after a run
SMALL_STUDY = SUPPORT / "small_study.toml"
CLUTTERED_STUDY = SUPPORT / "cluttered_study.toml"
LOAD_STUDY = SUPPORT / "load_study.toml"
