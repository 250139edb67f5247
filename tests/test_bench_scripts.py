"""Every benchmark script starts (its imports resolve when run as `python bench/NAME.py`).

Run as a script, a file's own folder comes first on the import path, where bench/http.py and
bench/planners.py would hide the standard library's http and the planners package.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[1] / "bench"
WITH_OPTIONS = (
    "dashboard.py",
    "export.py",
    "first_frame.py",
    "http.py",
    "meshes.py",
    "power.py",
    "viewer.py",
)


@pytest.mark.parametrize("script", WITH_OPTIONS)
def test_the_benchmark_script_starts(script: str) -> None:
    result = subprocess.run(
        [sys.executable, str(BENCH / script), "--help"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=BENCH.parent,
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert "usage:" in result.stdout


def test_every_script_with_options_is_covered() -> None:
    # Scripts: files that run as __main__ (bench/processes.py and scratch_db.py are helpers).
    texts = {path.name: path.read_text(encoding="utf-8") for path in BENCH.glob("*.py")}
    with_argparse = {
        name for name, text in texts.items() if "argparse" in text and "__main__" in text
    }
    assert with_argparse == set(WITH_OPTIONS)
