"""The tests' plan cache: every study's motions (and the robot's meshes) planned once, then read
from disk by every test, every pytest-xdist worker and every later run of this checkout.

It lives under the checkout's data/cache/ (`make clean` removes it): a fresh clone plans each
study once, in its first run. The planners' and meshes' caches write atomically and key every
entry by what it was made from, so sharing them changes no result; the lock only keeps two
workers from planning the same study at once (the second waits, then reads what the first
wrote).
"""

from __future__ import annotations

import fcntl
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from tests.support.paths import REPO_ROOT

PLAN_CACHE = REPO_ROOT / "data" / "cache" / "tests"


@contextmanager
def exclusive(folder: Path, name: str) -> Iterator[None]:
    """Hold the lock `name` of `folder`: one process at a time."""
    with open(folder / f".{name}.lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
