"""Load and crash tests: scripted crowds against a real `python -m app serve` over TCP.

Each runs on SQLite and, where STUDY_TEST_POSTGRES_URL is set (`.ci/run` sets it), PostgreSQL.
STUDY_TEST_LOAD_PARTICIPANTS sets the crowd (`.ci/run`: 100; default 30).
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest
from alembic import command

from app.core.migrate import alembic_config, upgrade_to_head
from app.simulate.server import ServerProcess

LOAD_STUDY = Path(__file__).parent / "load_study.toml"
POSTGRES_URL = os.environ.get("STUDY_TEST_POSTGRES_URL")
PARTICIPANTS = int(os.environ.get("STUDY_TEST_LOAD_PARTICIPANTS", "30"))
ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts" / "load"


@pytest.fixture(params=["sqlite", "postgresql"])
def backend_url(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """A migrated, empty database of each backend."""
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path / 'study.db'}"
    else:
        if not POSTGRES_URL:
            pytest.skip("STUDY_TEST_POSTGRES_URL is not set")
        url = POSTGRES_URL
        command.downgrade(alembic_config(url), "base")
    upgrade_to_head(url)
    return url


def server_env(database_url: str, cache_dir: Path, **extra: str) -> dict[str, str]:
    """Settings of a load-test server: the load study, fast playback, no 3D views needed."""
    return {
        "STUDY_DATABASE_URL": database_url,
        "STUDY_DEFINITION": str(LOAD_STUDY),
        "STUDY_CACHE_DIR": str(cache_dir),
        "STUDY_ADMIN_PASSWORD": "load-test-password",
        "STUDY_PLAYBACK_SPEED": "50",
        "STUDY_REQUIRE_VIEWER": "false",
        "STUDY_VIEWER_ENABLED": "false",
        "STUDY_ENROL_RATE_PER_MINUTE": "0",  # every participant comes from 127.0.0.1
        **extra,
    }


@pytest.fixture
def server_factory(
    mesh_cache: Path, request: pytest.FixtureRequest
) -> Iterator[type[ServerProcess]]:
    """Builds ServerProcess objects whose logs go to test-artifacts/load/ and stops them after."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    made: list[ServerProcess] = []
    name = request.node.name.replace("/", "_").replace("[", "-").replace("]", "")

    def make(database_url: str, **extra: str) -> ServerProcess:
        log = ARTIFACTS / f"{name}.log"
        log.unlink(missing_ok=True)
        server = ServerProcess(server_env(database_url, mesh_cache, **extra), log_path=log)
        made.append(server)
        return server

    yield make  # type: ignore[misc]
    for server in made:
        server.stop()
