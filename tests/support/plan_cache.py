"""The test run's plan cache: every study's motions (and the robot's meshes) planned once per
run, then read from disk by every test and every pytest-xdist worker of the run.

The planners' and meshes' caches write atomically and key every entry by what it was made
from, so sharing them changes no result; the lock only keeps two workers from planning the
same study at once (the second waits, then reads what the first wrote).
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

RUN_CACHE = "plan-cache"


def run_folder(tmp_path_factory: pytest.TempPathFactory, name: str) -> Path:
    """A folder shared by every worker of this run (xdist gives each its own base temp under
    the run's), made if missing."""
    base = tmp_path_factory.getbasetemp()
    folder = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / name
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@contextmanager
def exclusive(folder: Path, name: str) -> Iterator[None]:
    """Hold the lock `name` of `folder`: one process of the run at a time."""
    with open(folder / f".{name}.lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
