"""Shared fixtures: a migrated database per test, app settings, an in-process client, the live
server, and every study's runtime planned once (tests/support/plan_cache.py).

Markers: tests under tests/browser/ are `browser`, under tests/load/ `load` (added here, by
folder); `slow` is marked on each expensive test. `make check` runs the rest.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Iterator
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from app.core.config import Settings
from app.core.migrate import upgrade_to_head
from app.main import create_app
from app.study.definition import DEFAULT_DEFINITION_PATH
from app.study.definition_loader import load_definition
from app.study.runtime import StudyRuntime, build_runtime
from planners.meshes import robot_visuals
from tests.support.live import LiveServer, serve_in_thread
from tests.support.paths import SMALL_STUDY
from tests.support.plan_cache import PLAN_CACHE, exclusive
from tests.support.settings import small_study_settings, with_viewer

TESTS = Path(__file__).resolve().parent
MARKS_BY_FOLDER = {"browser": pytest.mark.browser, "load": pytest.mark.load}
RATE_HZ = 30.0  # Settings' playback_hz: the served studies' motions are the same entries


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark each test by its folder (tests/browser/ `browser`, tests/load/ `load`); put the tests
    of the one PostgreSQL database into one xdist group (`--dist loadgroup`: one at a time)."""
    for item in items:
        folder = item.path.resolve().relative_to(TESTS).parts[0]
        if folder in MARKS_BY_FOLDER:
            item.add_marker(MARKS_BY_FOLDER[folder])
        if item.get_closest_marker("postgresql"):
            item.add_marker(pytest.mark.xdist_group("postgresql"))


@pytest.fixture(scope="session")
def migrated_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One database migrated to head; each test gets its own copy."""
    path = tmp_path_factory.mktemp("template") / "study.db"
    upgrade_to_head(f"sqlite:///{path}")
    return path


@pytest.fixture
def database_url(tmp_path: Path, migrated_template: Path) -> str:
    path = tmp_path / "study.db"
    shutil.copy(migrated_template, path)
    return f"sqlite:///{path}"


@pytest.fixture(scope="session")
def plan_cache() -> Path:
    """The tests' cache (planned motions, decimated meshes) under data/cache/, shared by every
    test and worker: each study is planned once."""
    (PLAN_CACHE / "motions").mkdir(parents=True, exist_ok=True)
    return PLAN_CACHE


@pytest.fixture(scope="session")
def study_runtimes(plan_cache: Path) -> Callable[[Path], StudyRuntime]:
    """A study file's runtime, its motions planned once (then read from the plan cache)."""
    built: dict[Path, StudyRuntime] = {}

    def runtime_of(definition: Path) -> StudyRuntime:
        if definition not in built:
            with exclusive(plan_cache, definition.stem):
                built[definition] = build_runtime(
                    load_definition(definition), rate_hz=RATE_HZ, cache_dir=plan_cache
                )
        return built[definition]

    return runtime_of


@pytest.fixture(scope="module")
def runtime(
    request: pytest.FixtureRequest, study_runtimes: Callable[[Path], StudyRuntime]
) -> StudyRuntime:
    """The default study's runtime, or that of the study the module's `pytest.mark.study(path)`
    names."""
    marker = request.node.get_closest_marker("study")
    return study_runtimes(Path(marker.args[0]) if marker else DEFAULT_DEFINITION_PATH)


@pytest.fixture
def cache_dir(tmp_path: Path, plan_cache: Path) -> Path:
    """The test's own cache folder (the power job's files) with the run's planned motions."""
    folder = tmp_path / "cache"
    folder.mkdir()
    (folder / "motions").symlink_to(plan_cache / "motions", target_is_directory=True)
    return folder


@pytest.fixture
def settings(
    database_url: str, cache_dir: Path, study_runtimes: Callable[[Path], StudyRuntime]
) -> Settings:
    """Fast settings without the 3D server: a small study, sections 50x faster, no viewer."""
    study_runtimes(SMALL_STUDY)  # planned before any app plans it
    return small_study_settings(database_url, cache_dir)


@pytest.fixture
def client(settings: Settings) -> Iterator[TestClient]:
    with TestClient(create_app(settings)) as test_client:
        yield test_client


@pytest.fixture
def live_server(settings: Settings, plan_cache: Path) -> Iterator[LiveServer]:
    """Serves the test's settings over TCP (uvicorn in a thread) until the test ends; each call
    starts a server and returns its base URL ("http://127.0.0.1:PORT").

    `viewer_speed`: the real 3D server on, each section waiting for a viewer and played this
    much faster than real time; other keywords change the settings (`definition=...`).
    """
    with ExitStack() as servers:

        def serve(*, viewer_speed: float | None = None, **changes: Any) -> str:
            served = settings
            if viewer_speed is not None:
                served = with_viewer(served, plan_cache, playback_speed=viewer_speed)
            served = served.model_copy(update=changes)
            if served.viewer_enabled:
                with exclusive(plan_cache, "meshes"):  # decimated once, then read by every server
                    robot_visuals(ratio=served.mesh_ratio, cache_dir=served.cache_dir)
            address = servers.enter_context(serve_in_thread(served))
            return f"http://{address}"

        yield serve
