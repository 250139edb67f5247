"""Load and crash tests: scripted crowds against a real `python -m app serve` over TCP.

Each runs on SQLite and, where STUDY_TEST_POSTGRES_URL is set (`.ci/run` sets it), PostgreSQL.
STUDY_TEST_LOAD_PARTICIPANTS sets the crowd (`.ci/run`: 100; default 30).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from alembic import command

from app.core.migrate import alembic_config, upgrade_to_head
from app.simulate.server import ServerProcess
from tests.support.databases import ON_POSTGRESQL, POSTGRES_URL
from tests.support.load import ARTIFACTS, ServerFactory, server_env


@pytest.fixture(params=["sqlite", pytest.param("postgresql", marks=ON_POSTGRESQL)])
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


@pytest.fixture
def server_factory(plan_cache: Path, request: pytest.FixtureRequest) -> Iterator[ServerFactory]:
    """Builds ServerProcess objects whose logs go to test-artifacts/load/ and stops them after."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    made: list[ServerProcess] = []
    name = request.node.name.replace("/", "_").replace("[", "-").replace("]", "")

    def make(database_url: str, **extra: str) -> ServerProcess:
        log = ARTIFACTS / f"{name}.log"
        log.unlink(missing_ok=True)
        server = ServerProcess(server_env(database_url, plan_cache, **extra), log_path=log)
        made.append(server)
        return server

    yield make
    for server in made:
        server.stop()
