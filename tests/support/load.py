"""What the load and crash tests share: the crowd's size and a server's settings.

STUDY_TEST_LOAD_PARTICIPANTS sets the crowd (`.ci/run`: 100; default 30).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

from app.simulate.server import ServerProcess
from tests.support.paths import ARTIFACTS as ALL_ARTIFACTS
from tests.support.paths import LOAD_STUDY

PARTICIPANTS = int(os.environ.get("STUDY_TEST_LOAD_PARTICIPANTS", "30"))
ARTIFACTS = ALL_ARTIFACTS / "load"
ADMIN_PASSWORD = "load-test-password"

# server_factory's type: a database URL and extra STUDY_ settings -> a server not yet started.
ServerFactory = Callable[..., ServerProcess]


def server_env(database_url: str, cache_dir: Path, **extra: str) -> dict[str, str]:
    """Settings of a load-test server: the load study, fast playback, no 3D views needed."""
    return {
        "STUDY_DATABASE_URL": database_url,
        "STUDY_DEFINITION": str(LOAD_STUDY),
        "STUDY_CACHE_DIR": str(cache_dir),
        "STUDY_ADMIN_PASSWORD": ADMIN_PASSWORD,
        "STUDY_PLAYBACK_SPEED": "50",
        "STUDY_REQUIRE_VIEWER": "false",
        "STUDY_VIEWER_ENABLED": "false",
        "STUDY_ENROL_RATE_PER_MINUTE": "0",  # every participant comes from 127.0.0.1
        **extra,
    }
